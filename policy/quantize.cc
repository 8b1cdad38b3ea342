#include "policy/quantize.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <set>

namespace seereach::policy {

ActivationRanges CalibrateRanges(const std::shared_ptr<const PolicyModel>& model, int count,
                                 const std::function<void(int, CalibrationSample*)>& fill) {
  const ModelConfig& c = model->config();
  ActivationRanges ranges;
  ranges.max_abs.assign(model->layer_names().size(), 0.0f);
  SlowBranch slow(model);
  FastBranch fast(model);
  slow.set_observer(&ranges);
  fast.set_observer(&ranges);
  CalibrationSample s;
  s.rgbd.assign(4 * static_cast<size_t>(c.image_height) * c.image_width, 0.0f);
  s.instruction.assign(kInstructionLength, 0);
  s.proprio.assign(kProprioSize, 0.0f);
  for (int i = 0; i < count; ++i) {
    fill(i, &s);
    RunStatus status = slow.Run(s.rgbd.data(), s.instruction.data(), s.proprio.data());
    if (status == RunStatus::kOk) status = fast.Run(slow.features(), slow.g(), s.proprio.data());
    if (status != RunStatus::kOk) {
      throw ModelError(model->file().path(), "calibration sample " + std::to_string(i), RunStatusName(status));
    }
  }
  return ranges;
}

std::vector<TensorToWrite> QuantizeTensors(const ModelConfig& config, const std::vector<TensorToWrite>& fp32,
                                           const PolicyModel& model, const ActivationRanges& ranges) {
  std::set<std::string> quantizable;
  for (const TensorSpec& spec : ContractTensors(config)) {
    if (spec.quantizable) quantizable.insert(spec.name);
  }
  std::map<std::string, float> input_max;
  for (size_t i = 0; i < model.layer_names().size(); ++i) input_max[model.layer_names()[i]] = ranges.max_abs.at(i);

  std::vector<TensorToWrite> out;
  for (const TensorToWrite& t : fp32) {
    if (!quantizable.count(t.name) || t.dtype != DType::kFloat32) {
      out.push_back(t);
      continue;
    }
    const std::string layer = t.name.substr(0, t.name.size() - std::string(".weight").size());
    auto range = input_max.find(layer);
    if (range == input_max.end()) throw ModelError("(quantize)", "tensor " + t.name, "no calibrated input range");
    const int64_t rows = t.shape[0];
    const int64_t k = static_cast<int64_t>(t.values.size()) / rows;
    TensorToWrite q;
    q.name = t.name;
    q.shape = t.shape;
    q.dtype = DType::kInt8;
    q.int8_values.resize(t.values.size());
    TensorToWrite scale;
    scale.name = t.name + kWeightScaleSuffix;
    scale.shape = {rows};
    scale.values.resize(rows);
    for (int64_t r = 0; r < rows; ++r) {
      const float* w = t.values.data() + r * k;
      float m = 0.0f;
      for (int64_t i = 0; i < k; ++i) m = std::max(m, std::abs(w[i]));
      const float s = m > 0.0f ? m / 127.0f : 1.0f;
      scale.values[r] = s;
      for (int64_t i = 0; i < k; ++i) {
        const float v = std::clamp(std::round(w[i] / s), -127.0f, 127.0f);
        q.int8_values[r * k + i] = static_cast<int8_t>(v);
      }
    }
    TensorToWrite input;
    input.name = layer + kInputScaleSuffix;
    input.shape = {1};
    input.values = {range->second > 0.0f ? range->second / 127.0f : 1.0f};
    out.push_back(std::move(q));
    out.push_back(std::move(scale));
    out.push_back(std::move(input));
  }
  return out;
}

}  // namespace seereach::policy
