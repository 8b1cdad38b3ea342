#include "core/sha256.h"

#include <fstream>
#include <vector>

#include <openssl/evp.h>

#include "core/error.h"

namespace seereach {

struct Sha256::Context {
  Context() : evp(EVP_MD_CTX_new()) {}
  ~Context() { EVP_MD_CTX_free(evp); }
  EVP_MD_CTX* get() { return evp; }
  EVP_MD_CTX* evp;
};

Sha256::Sha256() : ctx_(std::make_unique<Context>()) {
  SEEREACH_CHECK(ctx_->evp != nullptr && EVP_DigestInit_ex(ctx_->get(), EVP_sha256(), nullptr) == 1,
                 "EVP_DigestInit_ex(sha256) failed");
}

Sha256::~Sha256() = default;

void Sha256::Update(const void* data, size_t n) {
  SEEREACH_CHECK(EVP_DigestUpdate(ctx_->get(), data, n) == 1, "EVP_DigestUpdate failed");
}

std::string Sha256::HexDigest() {
  unsigned char digest[EVP_MAX_MD_SIZE];
  unsigned int length = 0;
  SEEREACH_CHECK(EVP_DigestFinal_ex(ctx_->get(), digest, &length) == 1, "EVP_DigestFinal_ex failed");
  static const char* kHex = "0123456789abcdef";
  std::string hex;
  hex.reserve(2 * length);
  for (unsigned int i = 0; i < length; ++i) {
    hex.push_back(kHex[digest[i] >> 4]);
    hex.push_back(kHex[digest[i] & 15]);
  }
  return hex;
}

std::string Sha256OfBytes(std::string_view bytes) {
  Sha256 h;
  h.Update(bytes.data(), bytes.size());
  return h.HexDigest();
}

std::string Sha256OfFile(const std::filesystem::path& path) {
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

}  // namespace seereach
