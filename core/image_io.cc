#include "core/image_io.h"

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

}  // namespace seereach
