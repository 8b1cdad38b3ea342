#pragma once
// Runs a program as a child process and captures what it printed, for the
// end-to-end tests of the `seereach` executable. No shell is involved, so
// arguments are passed exactly as given.

#include <filesystem>
#include <string>
#include <vector>

namespace seereach::test_support {

struct ProcessResult {
  int exit_code = -1;  // the child's exit status when it exited normally
  int signal = 0;      // the signal that killed it, 0 when it exited
  std::string stdout_text;
  std::string stderr_text;
};

// Runs argv[0] with the arguments argv[1..] in `working_dir` (the current
// directory when empty); standard input is /dev/null. stdout and stderr go
// to files in a private temporary directory, never into `working_dir`.
ProcessResult RunProcess(const std::vector<std::string>& argv, const std::filesystem::path& working_dir = {});

}  // namespace seereach::test_support
