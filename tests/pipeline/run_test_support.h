#pragma once
// Shared by the `seereach run` / merge / slurm tests: simulated sessions,
// a byte-level listing of a workspace's outputs, and a child process that
// can be killed.

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <map>
#include <stdexcept>
#include <string>
#include <vector>

#include "pipeline/run_hash.h"
#include "tests/support/subprocess.h"

extern char** environ;

namespace seereach::test_support {

// `seereach sim` sessions s0..s{n-1} under `dir` (small images, with depth).
inline std::vector<std::filesystem::path> SimulateSessions(const std::filesystem::path& dir, int count, int bunches,
                                                           int views_per_bunch) {
  std::vector<std::filesystem::path> sessions;
  for (int i = 0; i < count; ++i) {
    const std::filesystem::path out = dir / ("s" + std::to_string(i));
    const ProcessResult r = RunProcess({SEEREACH_BIN, "sim", "--bunches", std::to_string(bunches), "--views-per-bunch",
                                        std::to_string(views_per_bunch), "--width", "320", "--height", "240", "--seed",
                                        std::to_string(100 + i), "--out", out.string()});
    if (r.exit_code != 0) throw std::runtime_error("sim failed: " + r.stderr_text);
    sessions.push_back(out);
  }
  return sessions;
}

// Relative path -> sha256 of every file under WORKSPACE/sessions and
// WORKSPACE/dataset: the outputs that must be identical between runs.
inline std::map<std::string, std::string> OutputHashes(const std::filesystem::path& workspace) {
  std::map<std::string, std::string> hashes;
  for (const char* part : {"sessions", "dataset"}) {
    const std::filesystem::path root = workspace / part;
    if (!std::filesystem::exists(root)) continue;
    for (auto it = std::filesystem::recursive_directory_iterator(root);
         it != std::filesystem::recursive_directory_iterator(); ++it) {
      if (!it->is_regular_file()) continue;
      hashes[std::string(part) + "/" + std::filesystem::relative(it->path(), root).generic_string()] =
          Sha256OfFile(it->path());
    }
  }
  return hashes;
}

// Starts argv with stdout/stderr into `log`; returns the pid.
inline pid_t Spawn(const std::vector<std::string>& argv, const std::filesystem::path& log) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, STDIN_FILENO, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, STDOUT_FILENO, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, STDOUT_FILENO, STDERR_FILENO);
  std::vector<char*> args;
  for (const std::string& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  pid_t pid = 0;
  const int error = ::posix_spawn(&pid, args[0], &actions, nullptr, args.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (error != 0) throw std::runtime_error("cannot start " + argv[0]);
  return pid;
}

// Waits for `pid`; returns its exit code, or 128 + signal.
inline int Wait(pid_t pid) {
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0) {
    if (errno != EINTR) throw std::runtime_error("waitpid failed");
  }
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
}

}  // namespace seereach::test_support
