// `seereach validate SESSION`: every problem, with file, item and field.

#include <cstdio>

#include "core/json.h"
#include "core/session_validate.h"
#include "pipeline/commands.h"

namespace seereach::cli {
namespace {

struct ValidateCommandOptions {
  std::string session;
  std::string report_json;
  bool no_files = false;
};

}  // namespace

void SetupValidateCommand(CLI::App& app, GlobalOptions* globals, RunFunction* run) {
  auto opts = std::make_shared<ValidateCommandOptions>();
  CLI::App* sub = app.add_subcommand("validate", "check a capture session and report every problem");
  sub->add_option("session", opts->session, "session directory (holds session.json)")->required();
  sub->add_option("--report", opts->report_json, "also write the findings as JSON to this file");
  sub->add_flag("--no-files", opts->no_files, "check the JSON only; do not decode images and depth");
  AddGlobalOptions(sub, globals, /*with_seed=*/false);
  *run = [opts, globals]() {
    ValidateOptions options;
    options.num_threads = ResolveThreads(globals->threads);
    options.check_files = !opts->no_files;
    const ValidationReport report = ValidateSession(opts->session, options);
    for (const Issue& w : report.warnings) std::fprintf(stderr, "warning: %s\n", w.ToString().c_str());
    PrintIssues(report.errors);
    if (!opts->report_json.empty()) {
      auto to_json = [](const std::vector<Issue>& issues) {
        Json out = Json::array();
        for (const Issue& i : issues) {
          out.push_back({{"file", i.file}, {"item", i.item}, {"field", i.field}, {"message", i.message}});
        }
        return out;
      };
      WriteJsonFile(
          opts->report_json,
          Json{{"valid", report.valid()}, {"errors", to_json(report.errors)}, {"warnings", to_json(report.warnings)}});
    }
    std::printf("%s: %s\n", opts->session.c_str(), report.Summary().c_str());
    return report.valid() ? ExitCode::kSuccess : ExitCode::kError;
  };
}

}  // namespace seereach::cli
