#include "sim/srgb.h"

#include <algorithm>
#include <cmath>

namespace seereach::sim {

SrgbEncoder::SrgbEncoder() {
  for (int i = 0; i < kSize; ++i) {
    const double c = static_cast<double>(i) / (kSize - 1);
    const double s = c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
    table_[i] = static_cast<uint8_t>(std::clamp(std::lround(255.0 * s), 0L, 255L));
  }
}

const SrgbEncoder& Srgb() {
  static const SrgbEncoder encoder;
  return encoder;
}

}  // namespace seereach::sim
