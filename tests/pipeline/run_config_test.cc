// PIPELINE.yaml and its flags: YAML scalars typed as YAML 1.2 says, unknown
// keys and wrong types named with their line, shard specs, session lists,
// and the schema listing exactly the options each stage takes.

#include <fstream>
#include <functional>
#include <set>

#include <gtest/gtest.h>

#include "core/config_file.h"
#include "core/error.h"
#include "pipeline/run.h"
#include "pipeline/run_config.h"
#include "pipeline/run_hash.h"
#include "pipeline/run_stages.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

std::string UsageMessage(const std::function<void()>& f) {
  try {
    f();
  } catch (const UsageError& e) {
    return e.what();
  }
  return "";
}

TEST(RunConfig, YamlScalarsAreTypedAndQuotedOnesStayStrings) {
  std::map<std::string, int> lines;
  const Json j =
      YamlToJson("a: 12\nb: -3\nc: 1.5e-3\nd: true\ne: ~\nf: \"12\"\ng: hello\nh: [1, x]\n", "f.yaml", &lines);
  EXPECT_EQ(j.at("a"), 12);
  EXPECT_EQ(j.at("b"), -3);
  EXPECT_DOUBLE_EQ(j.at("c").get<double>(), 1.5e-3);
  EXPECT_EQ(j.at("d"), true);
  EXPECT_TRUE(j.at("e").is_null());
  EXPECT_EQ(j.at("f"), "12");
  EXPECT_EQ(j.at("g"), "hello");
  EXPECT_EQ(j.at("h"), Json::array({1, "x"}));
  EXPECT_EQ(lines.at("/g"), 7);
  EXPECT_EQ(lines.at("/h/1"), 8);
  EXPECT_NE(UsageMessage([] { YamlToJson("a: 1\na: 2\n", "f.yaml", nullptr); }).find("f.yaml:2: key '/a' given twice"),
            std::string::npos);
  EXPECT_NE(UsageMessage([] { YamlToJson("a: [1, 2\n", "f.yaml", nullptr); }).find("not valid YAML"),
            std::string::npos);
  // Numbers beyond 64-bit integers or doubles stay the text they were
  // (found by fuzz_pipeline_config: std::stod threw out of the reader).
  EXPECT_EQ(ParseYamlScalar("1e999"), "1e999");
  EXPECT_EQ(ParseYamlScalar("1e-999"), "1e-999");
  EXPECT_EQ(ParseYamlScalar("99999999999999999999"), "99999999999999999999");
}

TEST(RunConfig, ShardSpecs) {
  const ShardSpec s = ParseShardSpec("2/5");
  EXPECT_EQ(s.index, 2);
  EXPECT_EQ(s.count, 5);
  for (const char* bad : {"3/2", "0/2", "1/0", "a/b", "1/", "/2", "1/2/3", "-1/2"}) {
    EXPECT_NE(UsageMessage([&] { ParseShardSpec(bad); }).find(std::string("'") + bad + "'"), std::string::npos) << bad;
  }
  // Round robin: every session in exactly one shard, sizes differ by at most one.
  std::vector<fs::path> sessions;
  for (int i = 0; i < 11; ++i) sessions.push_back("/x/s" + std::to_string(i));
  std::map<std::string, int> seen;
  for (int i = 1; i <= 4; ++i) {
    const auto subset = ShardSessions(sessions, ShardSpec{i, 4});
    EXPECT_GE(subset.size(), 2u);
    EXPECT_LE(subset.size(), 3u);
    for (const auto& p : subset) ++seen[p.string()];
  }
  EXPECT_EQ(seen.size(), 11u);
  for (const auto& [name, n] : seen) EXPECT_EQ(n, 1) << name;
}

TEST(RunConfig, FileAndFlagsMergeWithPathsRelativeToWhereTheyWereGiven) {
  TempDir tmp("seereach-config");
  fs::create_directories(tmp.path() / "data" / "a");
  fs::create_directories(tmp.path() / "data" / "b");
  const fs::path file = tmp.path() / "PIPELINE.yaml";
  std::ofstream(file)
      << "sessions_dir: data\nworkspace: ws\nseed: 4\nthreads: 3\n"
      << "options:\n  triangulate:\n    sigma_px: 2.0\nslurm:\n  mem_mb: 9000\n  setup: [\"module load x\"]\n";
  const RunConfig c =
      LoadRunConfig(file, {{"/seed", 8, "--seed"}, {"/options/triangulate/fuse_depth", false, "--set"}});
  EXPECT_EQ(c.sessions_dir, tmp.path() / "data");
  EXPECT_EQ(c.workspace, tmp.path() / "ws");
  EXPECT_EQ(c.seed, 8u);
  EXPECT_EQ(c.threads, 3);
  EXPECT_EQ(c.stage_options.at("triangulate").at("sigma_px"), 2.0);
  EXPECT_EQ(c.stage_options.at("triangulate").at("fuse_depth"), false);
  EXPECT_EQ(c.slurm.mem_mb, 9000);
  EXPECT_EQ(c.slurm.setup, std::vector<std::string>{"module load x"});
  const auto sessions = ResolveSessions(c);
  ASSERT_EQ(sessions.size(), 2u);
  EXPECT_EQ(sessions[0].filename(), "a");
  EXPECT_EQ(sessions[1].filename(), "b");

  // A session list: relative to the list, '#' comments; a missing entry is named with its line.
  std::ofstream(tmp.path() / "data" / "list.txt") << "# season 1\na\n\nnothere\n";
  RunConfig listed;
  listed.session_list = tmp.path() / "data" / "list.txt";
  EXPECT_NE(UsageMessage([&] { ResolveSessions(listed); }).find("list.txt:4: session directory"), std::string::npos);
}

TEST(RunConfig, UnknownKeysAndWrongTypesNameTheKeyAndLine) {
  TempDir tmp("seereach-config-bad");
  const fs::path file = tmp.path() / "p.yaml";
  std::ofstream(file) << "workspace: w\nslurm:\n  cpus: 4\n";
  EXPECT_NE(UsageMessage([&] { LoadRunConfig(file, {}); }).find("p.yaml:3: unknown key '/slurm/cpus'"),
            std::string::npos);
  std::ofstream(file, std::ios::trunc) << "workspace: w\nseed: -1\n";
  EXPECT_NE(UsageMessage([&] { LoadRunConfig(file, {}); }).find("p.yaml:2: key '/seed'"), std::string::npos);
  std::ofstream(file, std::ios::trunc) << "workspace: w\nstages: [triangulate, bake]\n";
  EXPECT_NE(UsageMessage([&] { LoadRunConfig(file, {}); }).find("key '/stages/1'"), std::string::npos);
  EXPECT_NE(UsageMessage([&] {
              LoadRunConfig("", {{"/options/label/eps", 1, "--set label.eps=1"}});
            }).find("--set label.eps=1: unknown key '/options/label/eps'"),
            std::string::npos);
  EXPECT_NE(UsageMessage([&] { LoadRunConfig(tmp.path() / "none.yaml", {}); }).find("no such file"), std::string::npos);
  // The association's depth limit: metres beyond min_depth_m.
  const RunConfig deeper = LoadRunConfig("", {{"/options/triangulate/association_max_depth_m", 8.0, "--set"}});
  EXPECT_EQ(deeper.stage_options.at("triangulate").at("association_max_depth_m"), 8.0);
  EXPECT_NE(UsageMessage([&] {
              LoadRunConfig("", {{"/options/triangulate/association_max_depth_m", 0.01,
                                  "--set triangulate.association_max_depth_m=0.01"}});
            }).find("key '/options/triangulate/association_max_depth_m'"),
            std::string::npos);
  // Bytes that are not UTF-8 (found by fuzz_pipeline_config: the schema's
  // string-length check read past a table on them) name their line.
  std::ofstream(file, std::ios::trunc) << "workspace: w\nseed: 1\nname: \x80\x80\x80\x80\x80\x80\x80\x80\n";
  EXPECT_NE(UsageMessage([&] { LoadRunConfig(file, {}); }).find("p.yaml:3: not valid UTF-8"), std::string::npos);
}

TEST(RunHash, Sha256AndTreeDigests) {
  // FIPS 180-2 test vectors.
  EXPECT_EQ(Sha256OfBytes("abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
  EXPECT_EQ(Sha256OfBytes(""), "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
  TempDir tmp("seereach-hash");
  std::ofstream(tmp.path() / "b.txt") << "abc";
  fs::create_directories(tmp.path() / "sub");
  std::ofstream(tmp.path() / "sub" / "a.txt") << "";
  std::ofstream(tmp.path() / ".hidden.tmp-1") << "ignored";
  const auto files = ListTree(tmp.path());
  ASSERT_EQ(files.size(), 2u);
  EXPECT_EQ(files[0].path, "b.txt");
  EXPECT_EQ(files[0].sha256, Sha256OfBytes("abc"));
  EXPECT_EQ(files[1].path, "sub/a.txt");
  EXPECT_EQ(TreeDigest(files), Sha256OfBytes(std::string("b.txt\0003\0", 8) + Sha256OfBytes("abc") + "\n" +
                                             std::string("sub/a.txt\0000\0", 12) + Sha256OfBytes("") + "\n"));
  // An unchanged (size, mtime) reuses the previous hash: a listing with a
  // planted hash shows it was not recomputed; a changed size is re-hashed.
  auto planted = files;
  planted[0].sha256 = std::string(64, '0');
  EXPECT_EQ(ListTree(tmp.path(), planted)[0].sha256, std::string(64, '0'));
  std::ofstream(tmp.path() / "b.txt", std::ios::trunc) << "abcd";
  EXPECT_EQ(ListTree(tmp.path(), planted)[0].sha256, Sha256OfBytes("abcd"));
}

}  // namespace
}  // namespace seereach
