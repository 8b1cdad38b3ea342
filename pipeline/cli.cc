#include "pipeline/cli.h"

#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <iostream>
#include <map>
#include <thread>

#include <fmt/format.h>

#include "core/blas_threads.h"
#include "core/executable_path.h"
#include "core/log.h"
#include "pipeline/commands.h"
#include "pipeline/stage_options.h"
#include "pipeline/torch_commands.h"

namespace seereach::cli {

int ResolveThreads(int threads) {
  if (threads > 0) return threads;
  return std::max(1u, std::thread::hardware_concurrency());
}

void AddGlobalOptions(CLI::App* app, GlobalOptions* globals, bool with_seed) {
  app->add_option("--log-level", globals->log_level, "trace, debug, info, warn, error or off")
      ->capture_default_str()
      ->check(CLI::IsMember({"trace", "debug", "info", "warn", "error", "off"}));
  app->add_option("--threads", globals->threads, "worker threads (0 = all cores)")
      ->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  if (with_seed) {
    app->add_option("--seed", globals->seed, "random seed; same inputs and seed give identical outputs")
        ->capture_default_str();
  }
}

std::string IssueKind(const Issue& issue) {
  std::string kind = issue.file + "\n";
  bool in_quote = false;
  for (size_t i = 0; i < issue.message.size(); ++i) {
    const char c = issue.message[i];
    if (c == '\'') {
      in_quote = !in_quote;
      if (in_quote) kind += "'*'";
    } else if (in_quote) {
      continue;
    } else if (std::isdigit(static_cast<unsigned char>(c))) {
      if (kind.back() != '#') kind += '#';
    } else {
      kind += c;
    }
  }
  return kind;
}

void PrintIssues(const std::vector<Issue>& issues) {
  std::map<std::string, int> total, shown;
  for (const Issue& issue : issues) ++total[IssueKind(issue)];
  for (const Issue& issue : issues) {
    const std::string kind = IssueKind(issue);
    int& n = shown[kind];
    if (n >= kMaxIssuesPerKind) continue;
    std::fprintf(stderr, "error: %s\n", issue.ToString().c_str());
    if (++n == kMaxIssuesPerKind && total[kind] > kMaxIssuesPerKind) {
      std::fprintf(stderr, "  ... and %d more of the same kind\n", total[kind] - kMaxIssuesPerKind);
    }
  }
}

namespace {

void PrintCommandList(const CLI::App& app) {
  std::printf("seereach %s — sign-aware vineyard harvesting toolkit\n\n", SEEREACH_VERSION);
  std::printf(
      "usage: seereach <command> [options]\n       seereach help <command>\n"
      "       seereach help options [STAGE]   (every stage option: flag, pipeline key, default, range)\n\n"
      "commands:\n");
  for (const CLI::App* sub : app.get_subcommands({})) {
    std::printf("  %-12s %s\n", sub->get_name().c_str(), sub->get_description().c_str());
  }
  std::printf(
      "\nexit codes: 0 success, 1 error (nothing written), 2 usage error,\n"
      "            3 finished but some items were rejected (see the rejects file)\n");
}

std::vector<std::string>& MutableCommandLine() {
  static std::vector<std::string> arguments;
  return arguments;
}

}  // namespace

const std::vector<std::string>& CommandLine() { return MutableCommandLine(); }

ExitCode ForwardToTorchExecutable(const char* command) {
  const std::filesystem::path self = ExecutablePath();
  if (self.empty()) {
    throw InputError(
        Issue{"/proc/self/exe", "", "",
              fmt::format("cannot find the running executable, so not {} beside it", kTorchExecutableName)});
  }
  const std::filesystem::path torch = self.parent_path() / kTorchExecutableName;
  std::vector<std::string> arguments = CommandLine();  // argv[0] and a command, or nothing forwards
  arguments[0] = torch.string();
  std::vector<char*> argv;
  for (std::string& a : arguments) argv.push_back(a.data());
  argv.push_back(nullptr);
  std::fflush(stdout);
  std::fflush(stderr);
  ::execv(torch.c_str(), argv.data());
  const int error = errno;
  throw InputError(Issue{torch.string(), "", "",
                         fmt::format("'seereach {}' runs in {} (libtorch), installed beside seereach; it could "
                                     "not be started: {} (install it there, or build the {} target)",
                                     command, kTorchExecutableName, std::strerror(error), kTorchExecutableName)});
}

int Main(int argc, char** argv, const TorchCommands* torch) {
  InitLogging();
  // seereach parallelises over views and sessions itself; libtorch's commands
  // size BLAS with their own thread count (trainer::InitTorchThreads).
  SetBlasThreads(1);
  MutableCommandLine().assign(argv, argv + argc);
  CLI::App app{"seereach: sign-aware vineyard harvesting toolkit", "seereach"};
  app.require_subcommand(0, 1);
  app.set_version_flag("--version", std::string("seereach ") + SEEREACH_VERSION);
  GlobalOptions globals;
  globals.torch = torch;
  RunFunction run;
  std::vector<std::pair<CLI::App*, RunFunction>> commands;
  for (CommandSetup setup : kCommands) {
    RunFunction command_run;
    setup(app, &globals, &command_run);
    commands.emplace_back(app.get_subcommands({}).back(), std::move(command_run));
  }
  std::vector<std::string> help_topic;
  bool help_schema = false;
  CLI::App* help = app.add_subcommand("help", "show the commands, the options of one command, or the stage options");
  help->add_option("command", help_topic,
                   "command to describe; 'options [STAGE]': every stage option with its flag, configuration key, "
                   "type, default, unit and range");
  help->add_flag("--schema", help_schema,
                 "with 'options': print the pipeline configuration's JSON Schema (schemas/pipeline_config.schema.json) "
                 "as the option tables make it");

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp&) {
    // `seereach --help` and `seereach <cmd> --help`
    CLI::App* chosen = nullptr;
    for (auto& [sub, fn] : commands)
      if (sub->parsed()) chosen = sub;
    // Nested commands (`import colmap --help`): describe the deepest one given.
    while (chosen) {
      CLI::App* deeper = nullptr;
      for (CLI::App* child : chosen->get_subcommands()) deeper = child;
      if (!deeper) break;
      chosen = deeper;
    }
    if (chosen) std::cout << chosen->help();
    else PrintCommandList(app);
    return 0;
  } catch (const CLI::CallForVersion&) {
    std::printf("seereach %s\n", SEEREACH_VERSION);
    return 0;
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "usage error: %s\n", e.what());
    std::fprintf(stderr, "run 'seereach help' for the commands, 'seereach help <command>' for options\n");
    return static_cast<int>(ExitCode::kUsage);
  }

  if (help->parsed() || app.get_subcommands().empty()) {
    if (help_topic.empty()) {
      PrintCommandList(app);
      return app.get_subcommands().empty() && !help->parsed() ? static_cast<int>(ExitCode::kUsage) : 0;
    }
    if (help_topic[0] == "options" && help_topic.size() <= 2) {
      try {
        std::cout << (help_schema ? PipelineConfigSchemaText()
                                  : StageOptionsText(help_topic.size() == 2 ? help_topic[1] : ""));
      } catch (const UsageError& e) {
        std::fprintf(stderr, "usage error: %s\n", e.what());
        return static_cast<int>(ExitCode::kUsage);
      }
      return 0;
    }
    if (help_topic.size() == 1) {
      for (auto& [sub, fn] : commands) {
        if (sub->get_name() == help_topic[0]) {
          std::cout << sub->help();
          return 0;
        }
      }
    }
    std::string topic;
    for (const std::string& word : help_topic) topic += (topic.empty() ? "" : " ") + word;
    std::fprintf(stderr, "usage error: unknown command '%s'\n", topic.c_str());
    return static_cast<int>(ExitCode::kUsage);
  }

  for (auto& [sub, fn] : commands) {
    if (!sub->parsed()) continue;
    if (!SetLogLevel(globals.log_level)) {
      std::fprintf(stderr, "usage error: unknown log level '%s'\n", globals.log_level.c_str());
      return static_cast<int>(ExitCode::kUsage);
    }
    try {
      return static_cast<int>(fn());
    } catch (const InputError& e) {
      PrintIssues(e.issues());
      if (e.issues().size() > 1) {
        std::fprintf(stderr, "%zu errors in total; nothing was written\n", e.issues().size());
      }
      return static_cast<int>(ExitCode::kError);
    } catch (const UsageError& e) {
      std::fprintf(stderr, "usage error: %s\n", e.what());
      return static_cast<int>(ExitCode::kUsage);
    } catch (const std::exception& e) {
      std::fprintf(stderr, "error: %s\n", e.what());
      return static_cast<int>(ExitCode::kError);
    }
  }
  return static_cast<int>(ExitCode::kUsage);
}

}  // namespace seereach::cli
