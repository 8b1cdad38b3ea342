#include "core/atomic_file.h"

#include <fcntl.h>
#include <unistd.h>

#include <stdio.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <random>
#include <sstream>
#include <stdexcept>

#include "core/error.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

std::string UniqueSuffix() {
  // Unique per process and call; not part of any output, so it need not be seeded.
  static thread_local std::mt19937_64 gen(std::random_device{}() ^ static_cast<uint64_t>(::getpid()));
  std::ostringstream os;
  os << std::hex << gen();
  return os.str();
}

void FsyncDirectory(const fs::path& dir) {
  int fd = ::open(dir.empty() ? "." : dir.c_str(), O_RDONLY | O_DIRECTORY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
}

[[noreturn]] void Fail(const fs::path& path, const std::string& what, int err) {
  throw std::runtime_error("cannot write " + path.string() + ": " + what + ": " + std::strerror(err));
}

}  // namespace

void AtomicWriteFile(const fs::path& path, std::string_view bytes) {
  const fs::path parent = path.parent_path();
  if (!parent.empty()) {
    std::error_code ec;
    fs::create_directories(parent, ec);
    if (ec) Fail(path, "creating directory " + parent.string(), ec.value());
  }
  const fs::path tmp =
      (parent.empty() ? fs::path(".") : parent) / ("." + path.filename().string() + ".tmp-" + UniqueSuffix());
  int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC, 0644);
  if (fd < 0) Fail(path, "creating temporary file", errno);
  size_t written = 0;
  while (written < bytes.size()) {
    ssize_t n = ::write(fd, bytes.data() + written, bytes.size() - written);
    if (n < 0) {
      if (errno == EINTR) continue;
      int err = errno;
      ::close(fd);
      ::unlink(tmp.c_str());
      Fail(path, "writing", err);
    }
    written += static_cast<size_t>(n);
  }
  if (::fsync(fd) != 0 || ::close(fd) != 0) {
    int err = errno;
    ::unlink(tmp.c_str());
    Fail(path, "flushing", err);
  }
  if (::rename(tmp.c_str(), path.c_str()) != 0) {
    int err = errno;
    ::unlink(tmp.c_str());
    Fail(path, "renaming into place", err);
  }
  FsyncDirectory(parent);
}

std::string ReadFileBytes(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    throw InputError(Issue{path.string(), "", "", "cannot open file for reading"});
  }
  std::ostringstream os;
  os << in.rdbuf();
  if (in.bad()) throw InputError(Issue{path.string(), "", "", "error while reading file"});
  return os.str();
}

AtomicDirectory::AtomicDirectory(fs::path target, bool replace) : target_(std::move(target)), replace_(replace) {
  if (target_.filename().empty()) target_ = target_.parent_path();
  if (!replace_ && fs::exists(target_)) {
    throw UsageError("output " + target_.string() + " already exists; choose another path or remove it");
  }
  const fs::path parent = target_.has_parent_path() ? target_.parent_path() : fs::path(".");
  std::error_code ec;
  fs::create_directories(parent, ec);
  if (ec) Fail(target_, "creating directory " + parent.string(), ec.value());
  staging_ = parent / ("." + target_.filename().string() + ".staging-" + UniqueSuffix());
  fs::create_directory(staging_, ec);
  if (ec) Fail(target_, "creating staging directory", ec.value());
}

AtomicDirectory::~AtomicDirectory() {
  if (!committed_) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void AtomicDirectory::Commit() {
  SEEREACH_CHECK(!committed_, "AtomicDirectory committed twice");
  const fs::path parent = target_.has_parent_path() ? target_.parent_path() : fs::path(".");
  if (fs::exists(target_)) {
    if (!replace_) {
      throw UsageError("output " + target_.string() + " appeared while writing; not replaced");
    }
    // RENAME_EXCHANGE swaps the two directories in one step, so readers see
    // the old output or the new one and never a missing directory.
    if (::renameat2(AT_FDCWD, staging_.c_str(), AT_FDCWD, target_.c_str(), RENAME_EXCHANGE) != 0) {
      Fail(target_, "swapping new output into place", errno);
    }
    committed_ = true;
    FsyncDirectory(parent);
    std::error_code ec;
    fs::remove_all(staging_, ec);  // now holds the old output
    return;
  }
  if (::rename(staging_.c_str(), target_.c_str()) != 0) Fail(target_, "renaming into place", errno);
  committed_ = true;
  FsyncDirectory(parent);
}

}  // namespace seereach
