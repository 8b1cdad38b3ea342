#include "policy_export/onnx_export.h"

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <stdexcept>

#include <onnx/checker.h>
#include <onnx/onnx_pb.h>
#include <onnx/shape_inference/implementation.h>

#include "core/error.h"

namespace seereach::policy_export {
namespace {

using policy::ModelConfig;
using policy::Variant;

// Builds one graph: initializers, nodes and typed inputs / outputs.
class GraphBuilder {
 public:
  GraphBuilder(const std::string& name, const ModelConfig& config) {
    model_.set_ir_version(kOnnxIrVersion);
    model_.set_producer_name("seereach");
    model_.set_producer_version("1");
    model_.set_doc_string("seereach policy, " + name + " part (docs/policy.md \"ONNX\"); batch 1");
    onnx::OperatorSetIdProto* op = model_.add_opset_import();
    op->set_domain("");
    op->set_version(kOnnxOpset);
    onnx::StringStringEntryProto* meta = model_.add_metadata_props();
    meta->set_key("seereach.policy_model");
    meta->set_value(policy::ModelConfigToJsonText(config));
    graph_ = model_.mutable_graph();
    graph_->set_name(name);
  }

  void Input(const std::string& name, const std::vector<int64_t>& shape) { Typed(graph_->add_input(), name, shape); }
  void Output(const std::string& name, const std::vector<int64_t>& shape) { Typed(graph_->add_output(), name, shape); }

  // A float initializer.
  const std::string& Constant(const std::string& name, const std::vector<int64_t>& shape,
                              const std::vector<float>& values) {
    onnx::TensorProto* t = graph_->add_initializer();
    t->set_name(name);
    t->set_data_type(onnx::TensorProto::FLOAT);
    for (int64_t d : shape) t->add_dims(d);
    t->set_raw_data(std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(float)));
    return t->name();
  }
  std::string Int64s(const std::string& name, const std::vector<int64_t>& values) {
    onnx::TensorProto* t = graph_->add_initializer();
    t->set_name(name);
    t->set_data_type(onnx::TensorProto::INT64);
    t->add_dims(static_cast<int64_t>(values.size()));
    t->set_raw_data(std::string(reinterpret_cast<const char*>(values.data()), values.size() * sizeof(int64_t)));
    return name;
  }

  onnx::NodeProto* Node(const std::string& op, const std::vector<std::string>& inputs, const std::string& output) {
    onnx::NodeProto* n = graph_->add_node();
    n->set_op_type(op);
    n->set_name(output);
    for (const std::string& i : inputs) n->add_input(i);
    n->add_output(output);
    return n;
  }
  static void Ints(onnx::NodeProto* n, const std::string& name, const std::vector<int64_t>& v) {
    onnx::AttributeProto* a = n->add_attribute();
    a->set_name(name);
    a->set_type(onnx::AttributeProto::INTS);
    for (int64_t x : v) a->add_ints(x);
  }
  static void Int(onnx::NodeProto* n, const std::string& name, int64_t v) {
    onnx::AttributeProto* a = n->add_attribute();
    a->set_name(name);
    a->set_type(onnx::AttributeProto::INT);
    a->set_i(v);
  }

  // y = x W^T + b (Gemm, transB = 1), the weights given as [out, in].
  std::string Linear(const std::string& x, const std::string& prefix, const std::vector<float>& w,
                     const std::vector<float>& b, int64_t out, int64_t in, const std::string& y) {
    const std::string wn = Constant(prefix + ".weight", {out, in}, w);
    const std::string bn = Constant(prefix + ".bias", {out}, b);
    Int(Node("Gemm", {x, wn, bn}, y), "transB", 1);
    return y;
  }
  std::string Relu(const std::string& x, const std::string& y) {
    Node("Relu", {x}, y);
    return y;
  }

  std::string Finish() {
    onnx::checker::check_model(model_);
    std::string bytes;
    if (!model_.SerializeToString(&bytes))
      throw std::runtime_error("cannot serialize the " + graph_->name() + " graph");
    const std::string error = CheckOnnx(bytes);
    if (!error.empty()) throw std::runtime_error(graph_->name() + " graph: " + error);
    return bytes;
  }

 private:
  static void Typed(onnx::ValueInfoProto* v, const std::string& name, const std::vector<int64_t>& shape) {
    v->set_name(name);
    onnx::TypeProto_Tensor* t = v->mutable_type()->mutable_tensor_type();
    t->set_elem_type(onnx::TensorProto::FLOAT);
    for (int64_t d : shape) t->mutable_shape()->add_dim()->set_dim_value(d);
  }
  onnx::ModelProto model_;
  onnx::GraphProto* graph_ = nullptr;
};

class Tensors {
 public:
  explicit Tensors(const std::vector<policy::TensorToWrite>& tensors) {
    for (const auto& t : tensors) {
      if (t.dtype != policy::DType::kFloat32)
        throw std::runtime_error("ONNX export: tensor " + t.name + " is not fp32");
      by_name_[t.name] = &t;
    }
  }
  const std::vector<float>& operator()(const std::string& name) const {
    auto it = by_name_.find(name);
    if (it == by_name_.end()) throw std::runtime_error("ONNX export: tensor " + name + " missing");
    return it->second->values;
  }

 private:
  std::map<std::string, const policy::TensorToWrite*> by_name_;
};

// (p - mean) / std, the model's proprioception normalisation.
std::string NormalizedProprio(GraphBuilder& b, const ModelConfig& c, const std::string& prefix) {
  b.Constant(prefix + "proprio_mean", {policy::kProprioSize}, {c.proprio_mean.begin(), c.proprio_mean.end()});
  b.Constant(prefix + "proprio_std", {policy::kProprioSize}, {c.proprio_std.begin(), c.proprio_std.end()});
  b.Node("Sub", {"proprio", prefix + "proprio_mean"}, prefix + "proprio_centred");
  b.Node("Div", {prefix + "proprio_centred", prefix + "proprio_std"}, prefix + "proprio_normalised");
  return prefix + "proprio_normalised";
}

std::string BuildSlow(const ModelConfig& c, const Tensors& w) {
  GraphBuilder b("slow", c);
  const int64_t ch = c.channels(), d = c.feature_dim(), t = c.tokens(), v = c.vocab_size;
  b.Input("rgbd", {1, 4, c.image_height, c.image_width});
  b.Input("instruction_weights", {1, v});
  b.Input("proprio", {1, policy::kProprioSize});
  const int64_t conv_in[4] = {4, ch, 2 * ch, 4 * ch}, conv_out[4] = {ch, 2 * ch, 4 * ch, 4 * ch};
  std::string x = "rgbd";
  for (int i = 0; i < 4; ++i) {
    const std::string name = "enc.conv" + std::to_string(i);
    b.Constant(name + ".weight", {conv_out[i], conv_in[i], 3, 3}, w(name + ".weight"));
    b.Constant(name + ".bias", {conv_out[i]}, w(name + ".bias"));
    onnx::NodeProto* n = b.Node("Conv", {x, name + ".weight", name + ".bias"}, name);
    GraphBuilder::Ints(n, "kernel_shape", {3, 3});
    GraphBuilder::Ints(n, "strides", {2, 2});
    GraphBuilder::Ints(n, "pads", {1, 1, 1, 1});
    x = b.Relu(name, name + ".relu");
  }
  // The token projection is a linear map of each pixel's 4c features: a 1x1
  // convolution, then (D, T) -> (T, D) row-major over (y, x).
  b.Constant("enc.token_proj.weight", {d, 4 * ch, 1, 1}, w("enc.token_proj.weight"));
  b.Constant("enc.token_proj.bias", {d}, w("enc.token_proj.bias"));
  GraphBuilder::Ints(b.Node("Conv", {x, "enc.token_proj.weight", "enc.token_proj.bias"}, "tokens_dhw"), "kernel_shape",
                     {1, 1});
  b.Node("Reshape", {"tokens_dhw", b.Int64s("shape_1_d_t", {1, d, t})}, "tokens_dt");
  GraphBuilder::Ints(b.Node("Transpose", {"tokens_dt"}, "tokens"), "perm", {0, 2, 1});
  // glob = relu(global_proj(mean over tokens)).
  b.Node("GlobalAveragePool", {"tokens_dhw"}, "tokens_mean_dhw");
  GraphBuilder::Int(b.Node("Flatten", {"tokens_mean_dhw"}, "tokens_mean"), "axis", 1);
  b.Relu(b.Linear("tokens_mean", "enc.global_proj", w("enc.global_proj.weight"), w("enc.global_proj.bias"), d, d,
                  "glob_pre"),
         "glob");
  // instr = w . E: the embedding table transposed as a Gemm weight, no bias.
  const std::vector<float>& e = w("enc.instr_embed.weight");
  std::vector<float> et(e.size());
  for (int64_t i = 0; i < v; ++i) {
    for (int64_t j = 0; j < d; ++j) et[j * v + i] = e[i * d + j];
  }
  b.Linear("instruction_weights", "enc.instr_embed_t", et, std::vector<float>(d, 0.0f), d, v, "instr");
  const std::string pn = NormalizedProprio(b, c, "enc.");
  b.Relu(b.Linear(pn, "enc.proprio_fc1", w("enc.proprio_fc1.weight"), w("enc.proprio_fc1.bias"), d,
                  policy::kProprioSize, "ps1_pre"),
         "ps1");
  b.Relu(b.Linear("ps1", "enc.proprio_fc2", w("enc.proprio_fc2.weight"), w("enc.proprio_fc2.bias"), d, d, "ps_pre"),
         "ps");
  GraphBuilder::Int(b.Node("Concat", {"glob", "instr", "ps"}, "fuse_in"), "axis", 1);
  b.Relu(b.Linear("fuse_in", "enc.fuse", w("enc.fuse.weight"), w("enc.fuse.bias"), d, 3 * d, "z_pre"), "z");
  b.Linear("z", "intent", w("intent.weight"), w("intent.bias"), policy::kNumOptions, d, "intent_logits");
  b.Output("tokens", {1, t, d});
  b.Output("z", {1, d});
  b.Output("intent_logits", {1, policy::kNumOptions});
  const Variant variant = c.variant;
  if (variant == Variant::kNoSignHead) {
    // g = z . 0: exactly zero for any finite z.
    b.Linear("z", "g_zero", std::vector<float>(d, 0.0f), {0.0f}, 1, d, "g");
  } else {
    const std::string head = variant == Variant::kPresence ? "presence" : "sign";
    const int64_t outs = c.sign_logits_size() > 0 ? c.sign_logits_size() : 1;
    b.Relu(b.Linear("z", head + ".fc1", w(head + ".fc1.weight"), w(head + ".fc1.bias"), d, d, "head_h_pre"), "head_h");
    b.Linear("head_h", head + ".fc2", w(head + ".fc2.weight"), w(head + ".fc2.bias"), outs, d, "sign_logits");
    b.Output("sign_logits", {1, outs});
    if (variant == Variant::kFull || variant == Variant::kNoGate) {
      GraphBuilder::Int(b.Node("Softmax", {"sign_logits"}, "sign_probs"), "axis", 1);
      b.Output("sign_probs", {1, 3});
      b.Linear("sign_probs", "g_helps_minus_hurts", {1.0f, -1.0f, 0.0f}, {0.0f}, 1, 3, "g");
    } else if (variant == Variant::kRegression) {
      b.Node("Tanh", {"sign_logits"}, "g");
    } else {
      b.Linear("z", "g_zero", std::vector<float>(d, 0.0f), {0.0f}, 1, d, "g");
    }
  }
  b.Output("g", {1, 1});
  return b.Finish();
}

std::string BuildFast(const ModelConfig& c, const Tensors& w) {
  GraphBuilder b("fast", c);
  const int64_t d = c.feature_dim(), t = c.tokens(), k3 = 3 * c.action_chunk,
                nk = policy::kCommandSize * c.action_chunk;
  b.Input("tokens", {1, t, d});
  b.Input("z", {1, d});
  b.Input("intent_logits", {1, policy::kNumOptions});
  b.Input("g", {1, 1});
  b.Input("proprio", {1, policy::kProprioSize});
  const std::string pn = NormalizedProprio(b, c, "fast.");
  b.Relu(b.Linear(pn, "fast.proprio_fc1", w("fast.proprio_fc1.weight"), w("fast.proprio_fc1.bias"), d,
                  policy::kProprioSize, "pf1_pre"),
         "pf1");
  b.Relu(b.Linear("pf1", "fast.proprio_fc2", w("fast.proprio_fc2.weight"), w("fast.proprio_fc2.bias"), d, d, "pf_pre"),
         "pf");
  b.Node("Add", {"z", "pf"}, "q0");
  b.Node("Reshape", {"tokens", b.Int64s("shape_t_d", {t, d})}, "tokens_td");
  const float inv_sqrt_d = 1.0f / std::sqrt(static_cast<float>(d));
  for (const std::string s : {"base", "arm"}) {
    // The 1/sqrt(D) of the scores folded into q's weights and bias.
    std::vector<float> wq = w(s + ".q.weight"), bq = w(s + ".q.bias");
    for (float& x : wq) x *= inv_sqrt_d;
    for (float& x : bq) x *= inv_sqrt_d;
    b.Linear("q0", s + ".q_scaled", wq, bq, d, d, s + ".q");
    b.Linear("tokens_td", s + ".k", w(s + ".k.weight"), w(s + ".k.bias"), d, d, s + ".keys");
    b.Linear("tokens_td", s + ".v", w(s + ".v.weight"), w(s + ".v.bias"), d, d, s + ".values");
    GraphBuilder::Ints(b.Node("Transpose", {s + ".q"}, s + ".q_t"), "perm", {1, 0});
    b.Node("MatMul", {s + ".keys", s + ".q_t"}, s + ".scores_t");
    GraphBuilder::Ints(b.Node("Transpose", {s + ".scores_t"}, s + ".scores"), "perm", {1, 0});
    GraphBuilder::Int(b.Node("Softmax", {s + ".scores"}, s + ".attention"), "axis", 1);
    b.Node("MatMul", {s + ".attention", s + ".values"}, s + ".ctx");
    GraphBuilder::Int(b.Node("Concat", {s + ".ctx", "q0"}, s + ".fc1_in"), "axis", 1);
    b.Relu(b.Linear(s + ".fc1_in", s + ".fc1", w(s + ".fc1.weight"), w(s + ".fc1.bias"), d, 2 * d, s + ".h_pre"),
           s + ".h");
    b.Linear(s + ".h", s + ".cmd", w(s + ".cmd.weight"), w(s + ".cmd.bias"), k3, d, s + ".commands");
    b.Linear(s + ".h", s + ".opt", w(s + ".opt.weight"), w(s + ".opt.bias"), policy::kNumOptions, d, s + ".options");
  }
  // option logits = intent + base.opt + arm.opt + g * gate.w (g as a 1 x 1 Gemm input).
  b.Node("Add", {"intent_logits", "base.options"}, "options_1");
  b.Node("Add", {"options_1", "arm.options"}, "options_2");
  b.Linear("g", "gate", w("gate.w"), std::vector<float>(policy::kNumOptions, 0.0f), policy::kNumOptions, 1,
           "gate_term");
  b.Node("Add", {"options_2", "gate_term"}, "option_logits");
  GraphBuilder::Int(b.Node("Softmax", {"option_logits"}, "option_probs"), "axis", 1);
  // commands[k*6 + ch] = (base | arm)[k*3 + ch mod 3] * command_scale[ch]: one
  // non-zero per row of a constant map of cat(base, arm).
  GraphBuilder::Int(b.Node("Concat", {"base.commands", "arm.commands"}, "commands_streams"), "axis", 1);
  std::vector<float> map(static_cast<size_t>(nk * nk), 0.0f);
  for (int64_t kk = 0; kk < c.action_chunk; ++kk) {
    for (int ch = 0; ch < policy::kCommandSize; ++ch) {
      const int64_t src = ch < 3 ? kk * 3 + ch : k3 + kk * 3 + ch - 3;
      map[(kk * policy::kCommandSize + ch) * nk + src] = c.command_scale[ch];
    }
  }
  b.Linear("commands_streams", "command_layout", map, std::vector<float>(nk, 0.0f), nk, nk, "commands");
  b.Output("option_logits", {1, policy::kNumOptions});
  b.Output("option_probs", {1, policy::kNumOptions});
  b.Output("commands", {1, nk});
  return b.Finish();
}

}  // namespace

std::string OnnxModelConfigText(const std::string& file) {
  onnx::ModelProto m;
  std::ifstream in(file, std::ios::binary);
  if (!in || !m.ParseFromIstream(&in)) throw InputError(Issue{file, "", "", "not a readable ONNX model"});
  for (const auto& p : m.metadata_props()) {
    if (p.key() == "seereach.policy_model") return p.value();
  }
  throw InputError(Issue{file, "", "", "no seereach.policy_model metadata (not exported by seereach)"});
}

std::string CheckOnnx(const std::string& bytes) {
  onnx::ModelProto m;
  if (!m.ParseFromString(bytes)) return "not a serialized ONNX ModelProto";
  try {
    onnx::checker::check_model(m);
    // Strict: a node whose inferred shape disagrees with a declared output
    // (or cannot be inferred) is an error.
    onnx::shape_inference::InferShapes(m, onnx::OpSchemaRegistry::Instance(),
                                       onnx::ShapeInferenceOptions(/*check_type=*/true, /*strict=*/1));
  } catch (const std::exception& e) {
    return e.what();
  }
  if (m.graph().value_info_size() == 0) return "shape inference inferred no intermediate shapes";
  return "";
}

OnnxGraphs BuildOnnxGraphs(const ModelConfig& config, const std::vector<policy::TensorToWrite>& tensors) {
  const Tensors w(tensors);
  return {BuildSlow(config, w), BuildFast(config, w)};
}

void InstructionWeights(const int32_t* instruction, int vocab_size, float* weights) {
  std::fill(weights, weights + vocab_size, 0.0f);
  int count = 0;
  for (int i = 0; i < policy::kInstructionLength; ++i) {
    if (instruction[i] > 0 && instruction[i] < vocab_size) {
      weights[instruction[i]] += 1.0f;  // exact counts first, one division each after
      ++count;
    }
  }
  if (count == 0) return;
  for (int v = 0; v < vocab_size; ++v) weights[v] /= static_cast<float>(count);
}

}  // namespace seereach::policy_export
