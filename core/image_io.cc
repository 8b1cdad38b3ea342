#include "core/image_io.h"

#include <array>
#include <cstdint>
#include <fstream>
#include <stdexcept>
#include <string_view>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"

namespace seereach {

void WriteImageAtomic(const std::filesystem::path& path, const cv::Mat& image) {
  std::vector<uchar> bytes;
  // PNG compression 3 is OpenCV's default and deterministic across runs.
  if (!cv::imencode(path.extension().string(), image, bytes)) {
    throw std::runtime_error("cannot encode image " + path.string());
  }
  AtomicWriteFile(path, std::string_view(reinterpret_cast<const char*>(bytes.data()), bytes.size()));
}

namespace {

uint32_t BigEndian(const unsigned char* p, int n) {
  uint32_t v = 0;
  for (int i = 0; i < n; ++i) v = (v << 8) | p[i];
  return v;
}

// PNG: the IHDR chunk comes first; width and height at bytes 16 and 20.
std::optional<cv::Size> PngSize(std::ifstream& in) {
  std::array<unsigned char, 24> head{};
  if (!in.read(reinterpret_cast<char*>(head.data()), head.size())) return std::nullopt;
  if (std::string_view(reinterpret_cast<const char*>(head.data()) + 12, 4) != "IHDR") return std::nullopt;
  const uint32_t w = BigEndian(&head[16], 4), h = BigEndian(&head[20], 4);
  if (w == 0 || h == 0 || w > 0x7fffffff || h > 0x7fffffff) return std::nullopt;
  return cv::Size(static_cast<int>(w), static_cast<int>(h));
}

// JPEG: walk the marker segments to the first start-of-frame (SOF0..SOF15
// except DHT C4, JPG C8 and DAC CC), which holds height and width.
std::optional<cv::Size> JpegSize(std::ifstream& in) {
  in.seekg(2);
  for (int segments = 0; segments < 10000; ++segments) {
    int c = in.get();
    if (c != 0xFF) return std::nullopt;
    while (c == 0xFF) c = in.get();  // fill bytes
    if (c == std::char_traits<char>::eof()) return std::nullopt;
    const int marker = c;
    if (marker == 0xD8 || marker == 0x01 || (marker >= 0xD0 && marker <= 0xD7)) continue;  // no length
    if (marker == 0xD9 || marker == 0xDA) return std::nullopt;  // end of image / scan before any SOF
    std::array<unsigned char, 2> len{};
    if (!in.read(reinterpret_cast<char*>(len.data()), 2)) return std::nullopt;
    const uint32_t length = BigEndian(len.data(), 2);
    if (length < 2) return std::nullopt;
    const bool sof = marker >= 0xC0 && marker <= 0xCF && marker != 0xC4 && marker != 0xC8 && marker != 0xCC;
    if (sof) {
      std::array<unsigned char, 5> f{};
      if (length < 7 || !in.read(reinterpret_cast<char*>(f.data()), 5)) return std::nullopt;
      const uint32_t h = BigEndian(&f[1], 2), w = BigEndian(&f[3], 2);
      if (w == 0 || h == 0) return std::nullopt;
      return cv::Size(static_cast<int>(w), static_cast<int>(h));
    }
    in.seekg(length - 2, std::ios::cur);
    if (!in) return std::nullopt;
  }
  return std::nullopt;
}

}  // namespace

std::optional<cv::Size> ReadImageSize(const std::filesystem::path& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return std::nullopt;
  std::array<unsigned char, 8> magic{};
  if (in.read(reinterpret_cast<char*>(magic.data()), magic.size())) {
    static constexpr std::array<unsigned char, 8> kPng = {0x89, 'P', 'N', 'G', 0x0D, 0x0A, 0x1A, 0x0A};
    if (magic == kPng) {
      in.seekg(0);
      return PngSize(in);
    }
    if (magic[0] == 0xFF && magic[1] == 0xD8) return JpegSize(in);
  }
  const cv::Mat m = cv::imread(path.string(), cv::IMREAD_UNCHANGED);
  if (m.empty()) return std::nullopt;
  return m.size();
}

}  // namespace seereach
