#pragma once
// Where the running executable is, for finding files installed beside it.

#include <filesystem>

namespace seereach {

// The absolute, symlink-free path of the running executable (Linux:
// /proc/self/exe); empty when the system does not say.
std::filesystem::path ExecutablePath();

// True when `path` is `root` or lies below it (both made absolute and
// symlink-free first; false when either does not exist).
bool IsWithin(const std::filesystem::path& path, const std::filesystem::path& root);

}  // namespace seereach
