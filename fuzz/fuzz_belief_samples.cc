// BELIEF_DIR/samples.bin as the audit reads it (labeling/belief.h,
// BeliefSamplesFromBytes), against a fixed belief of two entries with one
// and two leaves and 4 samples each; the seed corpus is that belief's own
// file (scripts/fuzz writes it with --write-seed).
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "core/error.h"
#include "labeling/belief.h"

namespace {

seereach::Belief FixedBelief() {
  seereach::Belief belief;
  belief.num_samples = 4;
  for (int e = 0; e < 2; ++e) {
    seereach::BeliefEntry entry;
    entry.view_id = 10 + e;
    entry.bunch_instance_id = 1;
    for (int j = 0; j <= e; ++j) {
      seereach::LeafBelief leaf;
      leaf.leaf_instance_id = 100 + j;
      entry.leaves.push_back(leaf);
    }
    belief.entries.push_back(entry);
  }
  return belief;
}

}  // namespace

// `fuzz_belief_samples --write-seed FILE`: a valid file for the fixed belief.
extern "C" int LLVMFuzzerInitialize(int* argc, char*** argv) {
  for (int i = 1; i + 1 < *argc; ++i) {
    if (std::strcmp((*argv)[i], "--write-seed") != 0) continue;
    const seereach::Belief belief = FixedBelief();
    std::vector<seereach::BeliefEntrySamples> samples(belief.entries.size());
    for (size_t e = 0; e < samples.size(); ++e) {
      const size_t n = belief.entries[e].leaves.size();
      auto& s = samples[e];
      s.weight.assign(4, 0.25);
      s.target_xyz.assign(12, 0.5);
      s.target_radius.assign(4, 0.01);
      s.d.assign(4, 0.7);
      s.sign.assign(4, 1);
      s.leaf_xyz.assign(n, std::vector<double>(12, 0.4));
      s.leaf_radius.assign(n, std::vector<double>(4, 0.04));
      s.L.assign(n, std::vector<double>(4, 0.3));
      s.delta_L.assign(n, std::vector<double>(4, 0.02));
      s.d_star.assign(n, std::vector<double>(4, 0.5));
      s.regime.assign(n, std::vector<uint8_t>(4, 1));
      s.leaf_sign.assign(n, std::vector<int8_t>(4, -1));
    }
    std::ofstream((*argv)[i + 1], std::ios::binary) << seereach::BeliefSamplesToBytes(belief, samples);
    std::exit(0);
  }
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const seereach::Belief belief = FixedBelief();
  const std::string bytes(reinterpret_cast<const char*>(data), size);
  try {
    seereach::BeliefSamplesFromBytes(bytes, belief, "samples.bin");
  } catch (const seereach::InputError&) {
  }
  return 0;
}
