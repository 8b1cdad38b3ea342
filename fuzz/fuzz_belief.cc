// BELIEF_DIR/belief.json as every later stage reads it: schema, then the
// meaning checks (probabilities, counts, quantile order, unique entries).
#include <filesystem>

#include "core/error.h"
#include "fuzz/fuzz_support.h"
#include "labeling/belief.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  std::filesystem::create_directories(fuzz::ScratchDir() / "belief");
  fuzz::WriteScratch("belief/belief.json", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    ReadBelief(fuzz::ScratchDir() / "belief");
  } catch (const InputError&) {
  }
  return 0;
}
