// CVAT XML to the COCO document.
#include "core/error.h"
#include "fuzz/fuzz_support.h"
#include "io/cvat_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  const auto path = fuzz::WriteScratch("annotations.xml", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    ConvertCvatXml(path, "frame_%06d.png");
  } catch (const InputError&) {
  }
  return 0;
}
