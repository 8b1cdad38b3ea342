#pragma once
// Errors and problem reports shared by every stage.
//
// Three tiers, as in COLMAP: SEEREACH_CHECK for broken invariants (a bug in
// seereach, aborts), InputError for bad input (thrown, caught by the CLI and
// turned into exit code 1), and options validation returning false with a
// message (usage errors, exit code 2).

#include <filesystem>
#include <stdexcept>
#include <string>
#include <vector>

namespace seereach {

// Process exit codes, documented in the README.
enum class ExitCode : int {
  kSuccess = 0,
  kError = 1,     // nothing was written
  kUsage = 2,     // bad command line or options
  kRejected = 3,  // finished, but some items were rejected (see rejects file)
};

// One problem found in an input: where it is and what is wrong.
struct Issue {
  std::string file;     // path of the file, as given by the user
  std::string item;     // item id ("view 3", "camera 1", "annotation 17"), may be empty
  std::string field;    // JSON pointer into the file ("/views/2/world_from_cam"), may be empty
  std::string message;  // what is wrong, in words

  std::string ToString() const;
};

// Bad input: carries every issue found (at least one).
class InputError : public std::runtime_error {
 public:
  explicit InputError(Issue issue);
  explicit InputError(std::vector<Issue> issues);
  const std::vector<Issue>& issues() const { return issues_; }

 private:
  std::vector<Issue> issues_;
};

// Bad options or command line; the CLI maps it to exit code 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

[[noreturn]] void CheckFailed(const char* expr, const char* file, int line, const std::string& msg);

// JSON pointer escaping (RFC 6901) for building field paths.
std::string JsonPointerToken(const std::string& token);

}  // namespace seereach

#define SEEREACH_CHECK(cond, msg)                                           \
  do {                                                                      \
    if (!(cond)) ::seereach::CheckFailed(#cond, __FILE__, __LINE__, (msg)); \
  } while (false)
