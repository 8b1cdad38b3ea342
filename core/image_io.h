#pragma once
// Image writing through the atomic-write helper (encode in memory, then
// temp file + rename), so no stage ever leaves a torn PNG behind.

#include <filesystem>

#include <opencv2/core.hpp>

namespace seereach {

// Encodes by the file extension (.png, .jpg); 16-bit single-channel Mats
// become 16-bit PNGs. Throws std::runtime_error naming the path on failure.
void WriteImageAtomic(const std::filesystem::path& path, const cv::Mat& image);

}  // namespace seereach
