// Writes a native model file with random weights for a width and image
// size: the input of latency measurements (timings do not depend on the
// weights' values) and of manual runs of the CLI.
//   write_random_model OUT.srm [--width W] [--size PX] [--variant V] [--seed S]

#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "tests/policy/reference_model.h"

int main(int argc, char** argv) {
  using namespace seereach::policy;
  CLI::App app("write a policy model file with random weights");
  std::string out, variant = "full";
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
  CLI11_PARSE(app, argc, argv);
  Variant v = Variant::kFull;
  for (Variant c : {Variant::kFull, Variant::kNoGate, Variant::kNoSignHead, Variant::kRegression, Variant::kPresence}) {
    if (variant == VariantName(c)) v = c;
  }
  ModelConfig config = test::SmallConfig(v, width, size, size);
  config.vocab_size = vocab;
  config.action_chunk = chunk;
  try {
    WriteModelFile(out, config, test::RandomTensors(config, seed));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  return 0;
}
