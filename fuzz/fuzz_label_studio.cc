// Label Studio JSON export to the COCO document (after JSON parsing, which
// reports malformed JSON as InputError).
#include "core/error.h"
#include "core/json.h"
#include "fuzz/fuzz_support.h"
#include "io/label_studio_io.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  const auto path = fuzz::WriteScratch("export.json", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    ConvertLabelStudioJson(ReadJsonFile(path), path.string());
  } catch (const InputError&) {
  }
  return 0;
}
