#pragma once
// SHA-256 (OpenSSL libcrypto) as lower-case hex: content hashes for caches
// and for recording which input an output was made from.

#include <cstddef>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>

namespace seereach {

// Incremental digest. libcrypto failing is a broken invariant (CHECK), not
// bad input.
class Sha256 {
 public:
  Sha256();
  ~Sha256();
  Sha256(const Sha256&) = delete;
  Sha256& operator=(const Sha256&) = delete;
  void Update(const void* data, size_t n);
  // Ends the digest; the object is not reusable afterwards.
  std::string HexDigest();

 private:
  struct Context;  // OpenSSL's EVP context, kept out of this header
  std::unique_ptr<Context> ctx_;
};

std::string Sha256OfBytes(std::string_view bytes);
// Streams the file; throws InputError naming it when it cannot be read.
std::string Sha256OfFile(const std::filesystem::path& path);

}  // namespace seereach
