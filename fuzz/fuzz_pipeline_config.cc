// PIPELINE.yaml (`seereach run --config`): the YAML reader and the
// configuration's checks; a bad file is a UsageError naming the key.
#include "core/error.h"
#include "fuzz/fuzz_support.h"
#include "pipeline/run_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  const auto path = fuzz::WriteScratch("pipeline.yaml", std::string_view(reinterpret_cast<const char*>(data), size));
  try {
    LoadRunConfig(path, {});
  } catch (const UsageError&) {
  } catch (const InputError&) {
  }
  return 0;
}
