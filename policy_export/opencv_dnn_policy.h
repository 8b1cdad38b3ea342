#pragma once
// The exported ONNX graphs run by OpenCV's DNN module (cv::dnn::readNetFromONNX),
// the second runtime of the parity test and of `policy bench --onnx`. Kept
// out of policy/, whose runtime links Eigen only. OpenCV stays inside
// opencv_dnn_policy.cc.

#include <array>
#include <filesystem>
#include <memory>
#include <vector>

#include "policy/bench.h"
#include "policy/model_config.h"

namespace seereach::policy_export {

class OpenCvDnnPolicy {
 public:
  // Reads DIR/slow.onnx and DIR/fast.onnx; `config` is the model's (sizes).
  // Throws std::runtime_error naming the file when OpenCV cannot load one.
  OpenCvDnnPolicy(const std::filesystem::path& dir, const policy::ModelConfig& config);
  ~OpenCvDnnPolicy();
  OpenCvDnnPolicy(const OpenCvDnnPolicy&) = delete;
  OpenCvDnnPolicy& operator=(const OpenCvDnnPolicy&) = delete;

  // The runtime's inputs (policy/runtime.h): rgbd 4 x H x W, 16 token ids, 14 raw proprioception values.
  void RunSlow(const float* rgbd, const int32_t* instruction, const float* proprio);
  // The fast graph on the features of the last RunSlow() (or given ones).
  void RunFast(const float* proprio);
  void RunFast(const float* tokens, const float* z, const float* intent_logits, float g, const float* proprio);

  const std::vector<float>& tokens() const { return tokens_; }  // T x D
  const std::vector<float>& z() const { return z_; }
  const std::array<float, policy::kNumOptions>& intent_logits() const { return intent_; }
  const std::array<float, 3>& sign_probabilities() const {
    return sign_p_;
  }  // full / no-gate; regression: from g; else 0, 0, 1
  float g() const { return g_; }
  const std::array<float, policy::kNumOptions>& option_logits() const { return option_logits_; }
  const std::array<float, policy::kNumOptions>& option_probabilities() const { return option_p_; }
  const std::vector<float>& commands() const { return commands_; }  // K x 6, dataset units

 private:
  struct Nets;
  std::unique_ptr<Nets> nets_;
  policy::ModelConfig config_;
  std::vector<float> instruction_weights_, tokens_, z_, commands_;
  std::array<float, policy::kNumOptions> intent_{}, option_logits_{}, option_p_{};
  std::array<float, 3> sign_p_{};
  float g_ = 0.0f;
};

// `policy bench --onnx DIR`: the graphs in DIR timed through OpenCV DNN with
// the native bench's inputs and loops (policy/bench.h), OpenCV limited to one
// thread (as each native branch), idle and, with options.load_threads, under
// the same competing load.
policy::BenchRow BenchOpenCvDnn(const std::filesystem::path& dir, const policy::ModelConfig& config,
                                const policy::BenchOptions& options);

}  // namespace seereach::policy_export
