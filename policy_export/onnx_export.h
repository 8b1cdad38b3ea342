#pragma once
// The policy as two ONNX graphs with the trainer's cut (docs/policy.md
// "ONNX"): slow.onnx (RGB-D + instruction + proprioception -> tokens, z,
// intent logits, sign logits / probabilities, g) and fast.onnx (cached
// tokens, z, intent logits, g + fresh proprioception -> option logits and
// probabilities, command chunks in dataset units). Built with Debian's
// libonnx (ModelProto, opset 13, IR 7), checked with onnx::checker when
// written and shape-inferred separately. libonnx stays inside
// onnx_export.cc.

#include <cstdint>
#include <string>
#include <vector>

#include "policy/model_file.h"

namespace seereach::policy_export {

inline constexpr int kOnnxOpset = 13;
inline constexpr int kOnnxIrVersion = 7;

struct OnnxGraphs {
  std::string slow, fast;  // serialized ModelProto
};

// Both graphs for `config` from the model's fp32 tensors (the contract's
// names); each checked (onnx::checker::check_model) and shape-inferred in
// strict mode against its declared outputs. Throws std::runtime_error
// naming the graph on a failure.
OnnxGraphs BuildOnnxGraphs(const policy::ModelConfig& config, const std::vector<policy::TensorToWrite>& tensors);

// The slow graph's instruction input: the normalized bag of the non-pad
// tokens, w[v] = (occurrences of v among the non-pad ids) / (their
// number), w[0] = 0; all zero for an all-pad instruction. Then w . E is
// exactly the contract's masked mean of the embeddings, without a Gather
// on a graph input (which OpenCV's DNN module does not run).
void InstructionWeights(const int32_t* instruction, int vocab_size, float* weights);

// The model config JSON a graph carries (metadata "seereach.policy_model");
// throws std::runtime_error naming the file when it has none.
std::string OnnxModelConfigText(const std::string& file);

// Runs onnx::checker::check_model and strict shape inference on a
// serialized model; returns "" or the error.
std::string CheckOnnx(const std::string& bytes);

}  // namespace seereach::policy_export
