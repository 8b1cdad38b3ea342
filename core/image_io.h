#pragma once
// Image writing through the atomic-write helper (encode in memory, then
// temp file + rename), so no stage ever leaves a torn PNG behind.

#include <filesystem>
#include <optional>

#include <opencv2/core.hpp>

namespace seereach {

// Encodes by the file extension (.png, .jpg); 16-bit single-channel Mats
// become 16-bit PNGs. Throws std::runtime_error naming the path on failure.
void WriteImageAtomic(const std::filesystem::path& path, const cv::Mat& image);

// Width and height of an image file as stored (no EXIF rotation, as COLMAP
// and cv::IMREAD_UNCHANGED see it). PNG and JPEG are read from their
// headers without decoding, so importers can check hundreds of large photos
// quickly; other formats are decoded. nullopt when the file is not an image
// OpenCV can read.
std::optional<cv::Size> ReadImageSize(const std::filesystem::path& path);

}  // namespace seereach
