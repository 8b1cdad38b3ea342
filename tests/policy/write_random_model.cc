// Writes a native model file with random weights for a width and image
// size: the input of latency measurements (timings do not depend on the
// weights' values) and of manual runs of the CLI. --int8 also writes its
// int8 version (calibrated on 8 random inputs: fine for timing and file
// sizes, not for accuracy), --onnx the same weights as slow.onnx / fast.onnx.
//   write_random_model OUT.srm [--width W] [--size PX] [--variant V] [--seed S] [--int8 Q.srm] [--onnx DIR]

#include <cstdio>
#include <filesystem>
#include <string>

#include <CLI/CLI.hpp>

#include "policy/quantize.h"
#include "policy_export/onnx_export.h"
#include "tests/policy/reference_model.h"

int main(int argc, char** argv) {
  using namespace seereach::policy;
  CLI::App app("write a policy model file with random weights");
  std::string out, variant = "full", int8_out, onnx_dir;
  double width = 1.0;
  int size = 96, vocab = 40, chunk = 5;
  uint64_t seed = 1;
  app.add_option("out", out, "output .srm")->required();
  app.add_option("--width", width, "width multiplier w")->capture_default_str();
  app.add_option("--size", size, "image width = height (divisible by 16)")->capture_default_str();
  app.add_option("--vocab", vocab, "vocabulary size")->capture_default_str();
  app.add_option("--chunk", chunk, "action chunk K")->capture_default_str();
  app.add_option("--variant", variant, "full, no-gate, no-sign-head, regression, presence")->capture_default_str();
  app.add_option("--seed", seed, "weights seed")->capture_default_str();
  app.add_option("--int8", int8_out, "also write the int8 model here");
  app.add_option("--onnx", onnx_dir, "also write slow.onnx and fast.onnx into this directory");
  CLI11_PARSE(app, argc, argv);
  Variant v = Variant::kFull;
  for (Variant c : {Variant::kFull, Variant::kNoGate, Variant::kNoSignHead, Variant::kRegression, Variant::kPresence}) {
    if (variant == VariantName(c)) v = c;
  }
  ModelConfig config = test::SmallConfig(v, width, size, size);
  config.vocab_size = vocab;
  config.action_chunk = chunk;
  try {
    const auto tensors = test::RandomTensors(config, seed);
    WriteModelFile(out, config, tensors);
    if (!int8_out.empty()) {
      auto model = PolicyModel::Load(out);
      const ActivationRanges ranges = CalibrateRanges(model, 8, [&](int i, CalibrationSample* s) {
        const auto in = test::MakeInputs(config, 100 + i);
        s->rgbd = in.rgbd;
        s->instruction = in.instruction;
        s->proprio = in.proprio;
      });
      WriteModelFile(int8_out, config, QuantizeTensors(config, tensors, *model, ranges),
                     R"({"calibration": "8 random inputs (write_random_model): for timing only"})");
    }
    if (!onnx_dir.empty()) {
      const auto graphs = seereach::policy_export::BuildOnnxGraphs(config, tensors);
      std::filesystem::create_directories(onnx_dir);
      for (const auto& [name, bytes] : {std::pair{"slow.onnx", &graphs.slow}, std::pair{"fast.onnx", &graphs.fast}}) {
        std::FILE* f = std::fopen((std::filesystem::path(onnx_dir) / name).c_str(), "wb");
        if (!f || std::fwrite(bytes->data(), 1, bytes->size(), f) != bytes->size() || std::fclose(f) != 0) {
          throw std::runtime_error("cannot write " + onnx_dir + "/" + name);
        }
      }
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
