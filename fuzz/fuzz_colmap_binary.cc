// COLMAP binary files: the first byte picks cameras.bin, images.bin,
// rigs.bin or frames.bin, the rest is the file.
#include "core/error.h"
#include "fuzz/fuzz_support.h"
#include "io/colmap_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  if (size == 0) return 0;
  const std::string_view bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    switch (data[0] % 4) {
      case 0: ReadColmapCamerasBinary(fuzz::WriteScratch("cameras.bin", bytes)); break;
      case 1: ReadColmapImagesBinary(fuzz::WriteScratch("images.bin", bytes)); break;
      case 2: ReadColmapRigsBinary(fuzz::WriteScratch("rigs.bin", bytes)); break;
      default: ReadColmapFramesBinary(fuzz::WriteScratch("frames.bin", bytes)); break;
    }
  } catch (const InputError&) {
  }
  return 0;
}
