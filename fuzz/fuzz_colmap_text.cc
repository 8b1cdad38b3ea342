// COLMAP text model: cameras.txt, a NUL byte, images.txt. Bad input must be
// an InputError, never a crash, hang or sanitizer report.
#include "core/error.h"
#include "fuzz/fuzz_support.h"
#include "io/colmap_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  const auto [cameras, images] = fuzz::SplitAtNul(data, size);
  fuzz::WriteScratch("cameras.txt", cameras);
  fuzz::WriteScratch("images.txt", images);
  try {
    ReadColmapTextModel(fuzz::ScratchDir());
  } catch (const InputError&) {
  }
  return 0;
}
