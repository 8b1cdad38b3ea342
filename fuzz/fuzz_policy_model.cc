// The native policy model file (policy/model_file.h): any bytes either load
// or raise ModelError, never read outside the buffer. Files that load with a
// small model also run both branches once, so a file that passes validation
// cannot make the runtime index outside its weights.
#include <cstring>
#include <vector>

#include "policy/runtime.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach::policy;
  // A copy of exactly `size` bytes, so ASan sees any read past the end.
  std::vector<uint8_t> bytes(data, data + size);
  try {
    ModelFile file = ModelFile::FromBytes(bytes.data(), bytes.size(), "fuzz.srm");
    const ModelConfig& c = file.config();
    if (static_cast<int64_t>(c.image_height) * c.image_width > 64 * 64 || c.feature_dim() > 64) return 0;
    auto model = std::make_shared<const PolicyModel>(std::move(file));
    SlowBranch slow(model);
    FastBranch fast(model);
    std::vector<float> rgbd(4 * static_cast<size_t>(c.image_height) * c.image_width, 0.5f), proprio(kProprioSize, 0.0f);
    std::vector<int32_t> instruction(kInstructionLength, 0);
    instruction[0] = c.vocab_size - 1;
    if (slow.Run(rgbd.data(), instruction.data(), proprio.data()) == RunStatus::kOk) {
      fast.Run(slow.features(), slow.g(), proprio.data());
    }
  } catch (const ModelError&) {
  }
  return 0;
}
