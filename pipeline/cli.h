#pragma once
// The `seereach` command line: one executable, COLMAP-style subcommands.
// Every subcommand is a thin wrapper: it parses options into the options
// struct of a library function, calls it, prints its summary and maps the
// outcome to an exit code (README: 0 ok, 1 error, 2 usage, 3 rejects).

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "core/error.h"

namespace seereach::cli {

struct TorchCommands;  // pipeline/torch_commands.h

struct GlobalOptions {
  std::string log_level = "info";
  int threads = 0;  // 0 = all hardware threads
  uint64_t seed = 0;
  // The libtorch commands' in-process implementations; null in `seereach`,
  // which hands those commands to `seereach-torch`.
  const TorchCommands* torch = nullptr;
};

// Resolves threads = 0 to the hardware concurrency (at least 1).
int ResolveThreads(int threads);

// Adds --log-level and --threads (and --seed when `with_seed`) to `app`.
void AddGlobalOptions(CLI::App* app, GlobalOptions* globals, bool with_seed);

// A command's run function; returns the exit code. It may throw InputError
// (exit 1) or UsageError (exit 2).
using RunFunction = std::function<ExitCode()>;

// Each command file defines one of these; it adds its subcommand to `app`
// and stores what to run when the subcommand is chosen.
using CommandSetup = void (*)(CLI::App& app, GlobalOptions* globals, RunFunction* run);

// Runs the CLI; returns the process exit code. `torch` runs the libtorch
// commands in process (`seereach-torch`); without it they are forwarded.
int Main(int argc, char** argv, const TorchCommands* torch = nullptr);

// The arguments the running `Main` was given, argv[0] included.
const std::vector<std::string>& CommandLine();

// Prints the issues of an InputError to stderr, one per line, at most
// kMaxIssuesPerKind of each kind, then "... and N more of the same kind".
// Two issues are of one kind when they are in the same file and their
// messages differ only in numbers and 'quoted' text.
inline constexpr int kMaxIssuesPerKind = 10;
std::string IssueKind(const Issue& issue);
void PrintIssues(const std::vector<Issue>& issues);

}  // namespace seereach::cli
