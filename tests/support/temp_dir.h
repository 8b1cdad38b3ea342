#pragma once
// A fresh directory under the system temp dir, removed with everything in
// it when the object goes out of scope.

#include <cstdlib>
#include <filesystem>
#include <string>

namespace seereach::test_support {

class TempDir {
 public:
  explicit TempDir(const std::string& prefix = "seereach-test") {
    std::string name = (std::filesystem::temp_directory_path() / (prefix + "-XXXXXX")).string();
    if (!::mkdtemp(name.data())) std::abort();
    path_ = name;
  }
  ~TempDir() {
    std::error_code ec;
    std::filesystem::remove_all(path_, ec);
  }
  TempDir(const TempDir&) = delete;
  TempDir& operator=(const TempDir&) = delete;
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

}  // namespace seereach::test_support
