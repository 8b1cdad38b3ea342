#include "policy_export/opencv_dnn_policy.h"

#include <algorithm>
#include <cmath>
#include <stdexcept>

#include <opencv2/core/utility.hpp>
#include <opencv2/dnn.hpp>

#include "core/error.h"
#include "policy_export/onnx_export.h"

namespace seereach::policy_export {

struct OpenCvDnnPolicy::Nets {
  cv::dnn::Net slow, fast;
  std::vector<std::string> slow_outputs, fast_outputs;
};

namespace {

cv::dnn::Net Read(const std::filesystem::path& file) {
  cv::dnn::Net net;
  try {
    net = cv::dnn::readNetFromONNX(file.string());
  } catch (const cv::Exception& e) {
    throw InputError(Issue{file.string(), "", "", std::string("OpenCV DNN cannot read it: ") + e.what()});
  }
  net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
  net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  return net;
}

// A CV_32F blob of `shape` over `data` (no copy; OpenCV reads it in forward()).
cv::Mat Blob(const std::vector<int>& shape, const float* data) {
  return cv::Mat(static_cast<int>(shape.size()), shape.data(), CV_32F, const_cast<float*>(data));
}

void CopyOut(const cv::Mat& m, float* out, size_t n) {
  if (m.total() != n)
    throw std::runtime_error("OpenCV DNN output has " + std::to_string(m.total()) + " values, expected " +
                             std::to_string(n));
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  std::copy_n(c.ptr<float>(), n, out);
}

}  // namespace

OpenCvDnnPolicy::OpenCvDnnPolicy(const std::filesystem::path& dir, const policy::ModelConfig& config)
    : nets_(std::make_unique<Nets>()), config_(config) {
  for (const char* name : {"slow.onnx", "fast.onnx"}) {
    if (OnnxModelConfigText((dir / name).string()) != policy::ModelConfigToJsonText(config)) {
      throw InputError(Issue{(dir / name).string(), "", "", "exported from another model config than the one given"});
    }
  }
  nets_->slow = Read(dir / "slow.onnx");
  nets_->fast = Read(dir / "fast.onnx");
  nets_->slow_outputs = {"tokens", "z", "intent_logits", "g"};
  if (config.variant == policy::Variant::kFull || config.variant == policy::Variant::kNoGate) {
    nets_->slow_outputs.push_back("sign_probs");
  }
  nets_->fast_outputs = {"option_logits", "option_probs", "commands"};
  instruction_weights_.assign(config.vocab_size, 0.0f);
  tokens_.assign(static_cast<size_t>(config.tokens()) * config.feature_dim(), 0.0f);
  z_.assign(config.feature_dim(), 0.0f);
  commands_.assign(static_cast<size_t>(policy::kCommandSize) * config.action_chunk, 0.0f);
}

OpenCvDnnPolicy::~OpenCvDnnPolicy() = default;

void OpenCvDnnPolicy::RunSlow(const float* rgbd, const int32_t* instruction, const float* proprio) {
  const policy::ModelConfig& c = config_;
  InstructionWeights(instruction, c.vocab_size, instruction_weights_.data());
  cv::dnn::Net& net = nets_->slow;
  net.setInput(Blob({1, 4, c.image_height, c.image_width}, rgbd), "rgbd");
  net.setInput(Blob({1, c.vocab_size}, instruction_weights_.data()), "instruction_weights");
  net.setInput(Blob({1, policy::kProprioSize}, proprio), "proprio");
  std::vector<cv::Mat> out;
  net.forward(out, nets_->slow_outputs);
  CopyOut(out[0], tokens_.data(), tokens_.size());
  CopyOut(out[1], z_.data(), z_.size());
  CopyOut(out[2], intent_.data(), intent_.size());
  CopyOut(out[3], &g_, 1);
  sign_p_ = {0.0f, 0.0f, 1.0f};
  if (out.size() > 4) CopyOut(out[4], sign_p_.data(), 3);
  // Regression reports (max(g, 0), max(-g, 0), 1 - |g|), as the trainer does.
  if (c.variant == policy::Variant::kRegression)
    sign_p_ = {std::max(g_, 0.0f), std::max(-g_, 0.0f), 1.0f - std::abs(g_)};
}

void OpenCvDnnPolicy::RunFast(const float* proprio) { RunFast(tokens_.data(), z_.data(), intent_.data(), g_, proprio); }

void OpenCvDnnPolicy::RunFast(const float* tokens, const float* z, const float* intent_logits, float g,
                              const float* proprio) {
  const policy::ModelConfig& c = config_;
  cv::dnn::Net& net = nets_->fast;
  float g_in = g;
  net.setInput(Blob({1, c.tokens(), c.feature_dim()}, tokens), "tokens");
  net.setInput(Blob({1, c.feature_dim()}, z), "z");
  net.setInput(Blob({1, policy::kNumOptions}, intent_logits), "intent_logits");
  net.setInput(Blob({1, 1}, &g_in), "g");
  net.setInput(Blob({1, policy::kProprioSize}, proprio), "proprio");
  std::vector<cv::Mat> out;
  net.forward(out, nets_->fast_outputs);
  CopyOut(out[0], option_logits_.data(), option_logits_.size());
  CopyOut(out[1], option_p_.data(), option_p_.size());
  CopyOut(out[2], commands_.data(), commands_.size());
}

policy::BenchRow BenchOpenCvDnn(const std::filesystem::path& dir, const policy::ModelConfig& config,
                                const policy::BenchOptions& options) {
  OpenCvDnnPolicy dnn(dir, config);
  const int threads = cv::getNumThreads();
  cv::setNumThreads(1);
  policy::BenchInputs in = policy::MakeBenchInputs(config);
  auto slow = [&] { dnn.RunSlow(in.rgbd.data(), in.instruction.data(), in.proprio.data()); };
  auto fast = [&] {
    in.proprio[0] += 0.01f;
    dnn.RunFast(in.proprio.data());
  };
  policy::BenchRow row;
  row.label = "OpenCV DNN (ONNX)";
  row.model = (dir / "slow.onnx").string() + " + fast.onnx";
  try {
    row.idle = policy::TimeBranches(slow, fast, options);
    if (options.load_threads > 0) {
      policy::CompetingLoad load(options.load_threads);
      row.loaded = policy::TimeBranches(slow, fast, options);
    }
  } catch (const cv::Exception& e) {
    cv::setNumThreads(threads);
    throw std::runtime_error(row.model + ": OpenCV DNN failed: " + e.what());
  }
  cv::setNumThreads(threads);
  return row;
}

}  // namespace seereach::policy_export
