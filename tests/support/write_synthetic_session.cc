// Writes a synthetic test session (core/synthetic.h) to a directory.
// Used to regenerate data/sample_session and by shell-level tests.

#include <cstdio>
#include <string>

#include <CLI/CLI.hpp>

#include "core/synthetic.h"

int main(int argc, char** argv) {
  CLI::App app{"write a synthetic seereach session with known geometry"};
  seereach::SyntheticSessionOptions options;
  std::string out;
  app.add_option("--out", out, "output session directory (must not exist)")->required();
  app.add_option("--views", options.num_views)->capture_default_str();
  app.add_option("--bunches", options.num_bunches)->capture_default_str();
  app.add_option("--leaves-per-bunch", options.leaves_per_bunch)->capture_default_str();
  app.add_option("--seed", options.seed)->capture_default_str();
  CLI11_PARSE(app, argc, argv);
  try {
    seereach::WriteSyntheticSession(seereach::MakeSyntheticSession(options), out);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "error: %s\n", e.what());
    return 1;
  }
  std::printf("wrote %s\n", out.c_str());
  return 0;
}
