#pragma once
// int8 quantization of a model (docs/policy.md "int8"): symmetric int8
// weights with one scale per output channel, and one activation scale per
// layer input, calibrated by running the fp32 model over sample inputs and
// taking max |x| (no clipping of anything the calibration saw). The
// exporter feeds it samples of the valid split; tests feed it any inputs.

#include <functional>
#include <memory>
#include <vector>

#include "policy/runtime.h"

namespace seereach::policy {

// One calibration input, in the runtime's layout.
struct CalibrationSample {
  std::vector<float> rgbd;           // 4 x H x W
  std::vector<int32_t> instruction;  // 16
  std::vector<float> proprio;        // 14 raw
};

// Runs `model` (fp32) over `count` samples, slow then fast on each with the
// sample's proprioception, and returns each layer's max |input|. `fill(i,
// sample)` writes sample i into buffers already sized for the model.
// Throws ModelError when a sample does not run (non-finite, bad token).
ActivationRanges CalibrateRanges(const std::shared_ptr<const PolicyModel>& model, int count,
                                 const std::function<void(int, CalibrationSample*)>& fill);

// The fp32 tensors with every quantizable weight replaced by its int8
// values, plus W.scale ([out]) and LAYER.input_scale ([1]) from `ranges`
// (indexed by model.layer_names()). Per row: scale = max |w| / 127 (1 for a
// zero row), q = round(w / scale). Input: scale = max |x| / 127 (1 when
// the calibration never saw a non-zero input).
std::vector<TensorToWrite> QuantizeTensors(const ModelConfig& config, const std::vector<TensorToWrite>& fp32,
                                           const PolicyModel& model, const ActivationRanges& ranges);

}  // namespace seereach::policy
