#include "core/error.h"

#include <cstdio>
#include <cstdlib>

namespace seereach {

std::string Issue::ToString() const {
  std::string out = file.empty() ? std::string("<input>") : file;
  if (!item.empty()) out += ": " + item;
  if (!field.empty()) out += ": field " + field;
  out += ": " + message;
  return out;
}

namespace {
std::string Join(const std::vector<Issue>& issues) {
  std::string out;
  for (const Issue& issue : issues) {
    if (!out.empty()) out += "\n";
    out += issue.ToString();
  }
  return out;
}
}  // namespace

InputError::InputError(Issue issue) : InputError(std::vector<Issue>{std::move(issue)}) {}

InputError::InputError(std::vector<Issue> issues) : std::runtime_error(Join(issues)), issues_(std::move(issues)) {}

void CheckFailed(const char* expr, const char* file, int line, const std::string& msg) {
  std::fprintf(stderr, "seereach: internal check failed at %s:%d: %s (%s)\n", file, line, expr, msg.c_str());
  std::abort();
}

std::string JsonPointerToken(const std::string& token) {
  std::string out;
  for (char c : token) {
    if (c == '~') out += "~0";
    else if (c == '/') out += "~1";
    else out += c;
  }
  return out;
}

}  // namespace seereach
