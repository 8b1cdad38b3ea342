#include "core/executable_path.h"

#include <system_error>

namespace seereach {

std::filesystem::path ExecutablePath() {
  std::error_code ec;
  std::filesystem::path exe = std::filesystem::canonical("/proc/self/exe", ec);
  if (ec) return {};
  return exe;
}

bool IsWithin(const std::filesystem::path& path, const std::filesystem::path& root) {
  std::error_code ec;
  const std::filesystem::path p = std::filesystem::canonical(path, ec);
  if (ec) return false;
  const std::filesystem::path r = std::filesystem::canonical(root, ec);
  if (ec) return false;
  const std::filesystem::path relative = p.lexically_relative(r);
  return !relative.empty() && *relative.begin() != "..";
}

}  // namespace seereach
