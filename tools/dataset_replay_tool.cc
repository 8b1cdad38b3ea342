// Test helper for the h5py test: re-simulates a stored demo and writes the
// directly rendered observation of one slow tick as raw bytes (RGB
// H x W x 3 uint8, then depth H x W uint16 little-endian).

#include <cstdio>
#include <fstream>
#include <string>

#include "dataset/dataset.h"

int main(int argc, char** argv) {
  if (argc != 5) {
    std::fprintf(stderr, "usage: %s FILE.h5 EPISODE_ID SLOW_TICK OUT.bin\n", argv[0]);
    return 2;
  }
  try {
    const seereach::sim::Observation obs =
        seereach::dataset::ReplayObservation(argv[1], std::stoll(argv[2]), std::stoi(argv[3]));
    std::ofstream out(argv[4], std::ios::binary);
    out.write(reinterpret_cast<const char*>(obs.rgb.data()), static_cast<std::streamsize>(obs.rgb.size()));
    out.write(reinterpret_cast<const char*>(obs.depth_mm.data()),
              static_cast<std::streamsize>(obs.depth_mm.size() * 2));
    return out ? 0 : 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
}
