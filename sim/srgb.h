#pragma once
// Linear [0, 1] to 8-bit sRGB through a table: cheap in the hot path and the
// same for every pixel and thread. The renderer and the harvest simulator's
// drawn leaves share it, so their pixels agree.

#include <cstdint>

namespace seereach::sim {

class SrgbEncoder {
 public:
  static constexpr int kSize = 4096;
  SrgbEncoder();
  uint8_t operator()(float linear) const {
    const float scaled = linear * (kSize - 1) + 0.5f;
    if (!(scaled > 0.0f)) return table_[0];
    return table_[scaled < kSize - 1 ? static_cast<int>(scaled) : kSize - 1];
  }

 private:
  uint8_t table_[kSize];
};

// The process-wide table.
const SrgbEncoder& Srgb();

}  // namespace seereach::sim
