// `seereach info SESSION`: a short human summary.

#include <cstdio>

#include "core/session_info.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct InfoCommandOptions {
  std::string session;
  bool json = false;
};

}  // namespace

void SetupInfoCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<InfoCommandOptions>();
  CLI::App* sub = app.add_subcommand("info", "summarise a capture session (cameras, views, annotations, depth)");
  sub->add_option("session", opts->session, "session directory")->required();
  sub->add_flag("--json", opts->json, "print the summary as JSON");
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts]() {
    const SessionSummary summary = SummarizeSession(opts->session);
    if (opts->json) std::printf("%s", DumpJson(summary.ToJson()).c_str());
    else std::printf("%s", summary.ToText().c_str());
    return ExitCode::kSuccess;
  };
}

}  // namespace seereach::cli
