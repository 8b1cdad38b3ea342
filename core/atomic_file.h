#pragma once
// Atomic writes: every file seereach writes goes through here, so an
// interrupted run leaves the old file or the new one, never a torn one.
// The data goes to a temporary file in the same directory (same filesystem,
// so rename is atomic), is fsync'ed, then renamed over the target; the
// directory is fsync'ed so the rename itself survives a crash.

#include <filesystem>
#include <string>
#include <string_view>

namespace seereach {

// Writes `bytes` to `path` atomically. Creates missing parent directories.
// Throws std::runtime_error naming the path on failure; the target is left
// untouched and the temporary file removed.
void AtomicWriteFile(const std::filesystem::path& path, std::string_view bytes);

// Reads a whole file; throws InputError naming the file if it cannot be read.
std::string ReadFileBytes(const std::filesystem::path& path);

// A directory that appears at its final path all at once. Files are written
// into staging() (a hidden sibling directory); Commit() renames it into
// place, replacing an existing directory only when `replace` was set. If the
// object is destroyed without Commit(), the staging directory is removed and
// the target is untouched.
class AtomicDirectory {
 public:
  AtomicDirectory(std::filesystem::path target, bool replace);
  ~AtomicDirectory();
  AtomicDirectory(const AtomicDirectory&) = delete;
  AtomicDirectory& operator=(const AtomicDirectory&) = delete;

  const std::filesystem::path& staging() const { return staging_; }
  const std::filesystem::path& target() const { return target_; }
  void Commit();

 private:
  std::filesystem::path target_;
  std::filesystem::path staging_;
  bool replace_;
  bool committed_ = false;
};

}  // namespace seereach
