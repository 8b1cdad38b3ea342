#pragma once
// SHA-256 of directory trees (core/sha256.h for bytes and files): the
// content hashes behind the cache of `seereach run`.

#include <cstdint>
#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include "core/sha256.h"

namespace seereach {

// One regular file of a tree, with what the stat cache compares.
struct TreeFile {
  std::string path;  // relative to the tree root, '/'-separated
  uint64_t size = 0;
  int64_t mtime_ns = 0;
  std::string sha256;
};

// The regular files under `root` (recursively, sorted by relative path),
// skipping hidden entries (names starting with '.': temporaries of
// interrupted writes). Hashes only files whose (path, size, mtime) is not
// in `previous` (a listing from an earlier call), so re-hashing an unchanged
// session costs one stat per file, as git's index does.
std::vector<TreeFile> ListTree(const std::filesystem::path& root, const std::vector<TreeFile>& previous = {});

// Digest of a listing: sha256 over "path\0size\0sha256\n" lines, in order.
// Independent of mtimes, so equal content gives equal digests anywhere.
std::string TreeDigest(const std::vector<TreeFile>& files);

}  // namespace seereach
