#include "pipeline/run_hash.h"

#include <sys/stat.h>

#include <algorithm>
#include <map>

#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

bool Hidden(const fs::path& p) {
  const std::string name = p.filename().string();
  return !name.empty() && name[0] == '.';
}

}  // namespace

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
