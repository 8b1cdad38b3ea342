#pragma once
// Shared by the fuzz targets: the parsers read files, so each input is
// written to files in one private directory per process.

#include <cstddef>
#include <cstdint>
#include <filesystem>
#include <string_view>

namespace seereach::fuzz {

// A directory that lives as long as the process.
const std::filesystem::path& ScratchDir();

// Writes `bytes` to ScratchDir() / name and returns the path.
std::filesystem::path WriteScratch(const char* name, std::string_view bytes);

// Splits the input at the first NUL byte (a two-file input); the second part
// is empty when there is none.
std::pair<std::string_view, std::string_view> SplitAtNul(const uint8_t* data, size_t size);

}  // namespace seereach::fuzz
