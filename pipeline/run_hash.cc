#include "pipeline/run_hash.h"

#include <sys/stat.h>

#include <algorithm>
#include <fstream>
#include <map>
#include <memory>

#include <openssl/evp.h>

#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

class Sha256 {
 public:
  Sha256() : ctx_(EVP_MD_CTX_new(), EVP_MD_CTX_free) {
    SEEREACH_CHECK(ctx_ && EVP_DigestInit_ex(ctx_.get(), EVP_sha256(), nullptr) == 1,
                   "EVP_DigestInit_ex(sha256) failed");
  }
  void Update(const void* data, size_t n) {
    SEEREACH_CHECK(EVP_DigestUpdate(ctx_.get(), data, n) == 1, "EVP_DigestUpdate failed");
  }
  std::string HexDigest() {
    unsigned char digest[EVP_MAX_MD_SIZE];
    unsigned int length = 0;
    SEEREACH_CHECK(EVP_DigestFinal_ex(ctx_.get(), digest, &length) == 1, "EVP_DigestFinal_ex failed");
    static const char* kHex = "0123456789abcdef";
    std::string hex;
    hex.reserve(2 * length);
    for (unsigned int i = 0; i < length; ++i) {
      hex.push_back(kHex[digest[i] >> 4]);
      hex.push_back(kHex[digest[i] & 15]);
    }
    return hex;
  }

 private:
  std::unique_ptr<EVP_MD_CTX, void (*)(EVP_MD_CTX*)> ctx_;
};

bool Hidden(const fs::path& p) {
  const std::string name = p.filename().string();
  return !name.empty() && name[0] == '.';
}

}  // namespace

std::string Sha256OfBytes(std::string_view bytes) {
  Sha256 h;
  h.Update(bytes.data(), bytes.size());
  return h.HexDigest();
}

std::string Sha256OfFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw InputError(Issue{path.string(), "", "", "cannot open file for reading"});
  Sha256 h;
  std::vector<char> buffer(1 << 20);
  while (in) {
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    if (in.gcount() > 0) h.Update(buffer.data(), static_cast<size_t>(in.gcount()));
  }
  if (in.bad()) throw InputError(Issue{path.string(), "", "", "error while reading file"});
  return h.HexDigest();
}

std::vector<TreeFile> ListTree(const fs::path& root, const std::vector<TreeFile>& previous) {
  std::map<std::string, const TreeFile*> known;
  for (const TreeFile& f : previous) known[f.path] = &f;
  std::vector<TreeFile> files;
  for (auto it = fs::recursive_directory_iterator(root); it != fs::recursive_directory_iterator(); ++it) {
    if (Hidden(it->path())) {
      if (it->is_directory()) it.disable_recursion_pending();
      continue;
    }
    if (!it->is_regular_file()) continue;
    struct stat st;
    if (::stat(it->path().c_str(), &st) != 0) {
      throw InputError(Issue{it->path().string(), "", "", "cannot stat file"});
    }
    TreeFile f;
    f.path = fs::relative(it->path(), root).generic_string();
    f.size = static_cast<uint64_t>(st.st_size);
    f.mtime_ns = static_cast<int64_t>(st.st_mtim.tv_sec) * 1000000000 + st.st_mtim.tv_nsec;
    const auto k = known.find(f.path);
    if (k != known.end() && k->second->size == f.size && k->second->mtime_ns == f.mtime_ns) {
      f.sha256 = k->second->sha256;
    } else {
      f.sha256 = Sha256OfFile(it->path());
    }
    files.push_back(std::move(f));
  }
  std::sort(files.begin(), files.end(), [](const TreeFile& a, const TreeFile& b) { return a.path < b.path; });
  return files;
}

std::string TreeDigest(const std::vector<TreeFile>& files) {
  std::string text;
  for (const TreeFile& f : files) {
    text += f.path;
    text.push_back('\0');
    text += std::to_string(f.size);
    text.push_back('\0');
    text += f.sha256;
    text.push_back('\n');
  }
  return Sha256OfBytes(text);
}

}  // namespace seereach
