#pragma once
// Real third-party test inputs (COLMAP models, CVAT exports, ROS 2 bags)
// are not part of the repository: their licences and sizes keep them out.
// They are read from $SEEREACH_FIXTURES_DIR, else from the checkout's
// git-ignored `fixtures/`; tests that need one skip when it is absent.
// docs/testing.md ("Third-party test inputs") lists each folder and its
// public source.

#include <cstdlib>
#include <filesystem>
#include <string>

namespace seereach::test_support {

// The folder `name` of the third-party fixtures (it may not exist).
inline std::filesystem::path ThirdPartyFixture(const std::string& name) {
  const char* dir = std::getenv("SEEREACH_FIXTURES_DIR");
  const std::filesystem::path root = dir != nullptr && *dir != '\0'
                                         ? std::filesystem::path(dir)
                                         : std::filesystem::path(SEEREACH_SOURCE_DIR) / "fixtures";
  return root / name;
}

}  // namespace seereach::test_support
