// Atomic writes: the content arrives whole, an existing file is replaced,
// and a failure leaves the old target and no temporary files behind.

#include "core/atomic_file.h"

#include <stdlib.h>

#include <filesystem>
#include <fstream>
#include <set>
#include <string>

#include <gtest/gtest.h>

#include "core/error.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

class AtomicFileTest : public ::testing::Test {
 protected:
  std::set<std::string> Entries(const fs::path& dir) const {
    std::set<std::string> out;
    for (const auto& e : fs::directory_iterator(dir)) out.insert(e.path().filename().string());
    return out;
  }

  test_support::TempDir tmp_{"seereach-atomic"};
  const fs::path dir_ = tmp_.path();
};

TEST_F(AtomicFileTest, WritesExactBytesAndCreatesParents) {
  const fs::path path = dir_ / "a" / "b" / "file.bin";
  std::string bytes = "hello\n";
  bytes += '\0';
  bytes += "\xff\x01 tail";
  AtomicWriteFile(path, bytes);
  EXPECT_EQ(ReadFileBytes(path), bytes);
  EXPECT_EQ(Entries(dir_ / "a" / "b"), std::set<std::string>{"file.bin"});
}

TEST_F(AtomicFileTest, EmptyContentGivesEmptyFile) {
  AtomicWriteFile(dir_ / "empty", "");
  EXPECT_TRUE(fs::is_regular_file(dir_ / "empty"));
  EXPECT_EQ(fs::file_size(dir_ / "empty"), 0u);
}

TEST_F(AtomicFileTest, ReplacesExistingFile) {
  const fs::path path = dir_ / "out.json";
  AtomicWriteFile(path, std::string(10000, 'x'));
  AtomicWriteFile(path, "short");
  EXPECT_EQ(ReadFileBytes(path), "short");
  EXPECT_EQ(Entries(dir_), std::set<std::string>{"out.json"});
}

TEST_F(AtomicFileTest, FailureLeavesTargetUntouchedAndNoTemporaries) {
  // The parent of the target is a regular file: creating the directory
  // fails (this works as root, unlike a read-only directory).
  const fs::path blocker = dir_ / "blocker";
  AtomicWriteFile(blocker, "I am a file");
  EXPECT_THROW(AtomicWriteFile(blocker / "child.txt", "data"), std::runtime_error);
  EXPECT_EQ(ReadFileBytes(blocker), "I am a file");
  EXPECT_EQ(Entries(dir_), std::set<std::string>{"blocker"});

  // The target is an existing directory: the rename fails after the data
  // was written to a temporary file, which must be removed again.
  const fs::path target = dir_ / "target";
  fs::create_directory(target);
  AtomicWriteFile(target / "keep", "kept");
  try {
    AtomicWriteFile(target, "replacement");
    FAIL() << "writing over a non-empty directory must fail";
  } catch (const std::runtime_error& e) {
    EXPECT_NE(std::string(e.what()).find(target.string()), std::string::npos) << e.what();
  }
  EXPECT_TRUE(fs::is_directory(target));
  EXPECT_EQ(ReadFileBytes(target / "keep"), "kept");
  EXPECT_EQ(Entries(dir_), (std::set<std::string>{"blocker", "target"}));
}

TEST_F(AtomicFileTest, ReadFileBytesNamesMissingFile) {
  const fs::path missing = dir_ / "missing.txt";
  try {
    ReadFileBytes(missing);
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].file, missing.string());
  }
}

TEST_F(AtomicFileTest, UncommittedDirectoryLeavesNothing) {
  const fs::path target = dir_ / "out";
  {
    AtomicDirectory out(target, /*replace=*/false);
    AtomicWriteFile(out.staging() / "a.txt", "a");
    EXPECT_TRUE(fs::exists(out.staging() / "a.txt"));
    EXPECT_FALSE(fs::exists(target));
  }
  EXPECT_FALSE(fs::exists(target));
  EXPECT_TRUE(Entries(dir_).empty());
}

TEST_F(AtomicFileTest, CommittedDirectoryAppears) {
  const fs::path target = dir_ / "out";
  AtomicDirectory out(target, /*replace=*/false);
  AtomicWriteFile(out.staging() / "sub" / "a.txt", "a");
  out.Commit();
  EXPECT_EQ(ReadFileBytes(target / "sub" / "a.txt"), "a");
  EXPECT_EQ(Entries(dir_), std::set<std::string>{"out"});
}

TEST_F(AtomicFileTest, CommitReplacesExistingDirectoryWhole) {
  const fs::path target = dir_ / "out";
  AtomicWriteFile(target / "old_only.txt", "old");
  AtomicWriteFile(target / "shared.txt", "old");
  {
    AtomicDirectory out(target, /*replace=*/true);
    AtomicWriteFile(out.staging() / "shared.txt", "new");
    EXPECT_EQ(ReadFileBytes(target / "shared.txt"), "old");  // untouched until Commit
    out.Commit();
  }
  EXPECT_EQ(ReadFileBytes(target / "shared.txt"), "new");
  EXPECT_FALSE(fs::exists(target / "old_only.txt"));
  EXPECT_EQ(Entries(dir_), std::set<std::string>{"out"});  // old copy and staging are gone
}

TEST_F(AtomicFileTest, NoReplaceRefusesExistingTarget) {
  const fs::path target = dir_ / "out";
  AtomicWriteFile(target / "x.txt", "x");
  EXPECT_THROW(AtomicDirectory(target, /*replace=*/false), UsageError);
  EXPECT_EQ(ReadFileBytes(target / "x.txt"), "x");
  EXPECT_EQ(Entries(dir_), std::set<std::string>{"out"});
}

TEST_F(AtomicFileTest, NoReplaceRefusesTargetThatAppearsBeforeCommit) {
  const fs::path target = dir_ / "out";
  AtomicDirectory out(target, /*replace=*/false);
  AtomicWriteFile(out.staging() / "mine.txt", "mine");
  AtomicWriteFile(target / "theirs.txt", "theirs");
  EXPECT_THROW(out.Commit(), UsageError);
  EXPECT_EQ(ReadFileBytes(target / "theirs.txt"), "theirs");
  EXPECT_FALSE(fs::exists(target / "mine.txt"));
}

}  // namespace
}  // namespace seereach
