// `seereach belief` and `seereach label` end to end through the real
// executable: sim → triangulate → belief → label; byte-identical outputs
// for any --threads; --inflate-cov through the recorded reconstruction;
// bad inputs exit 1, name the file and field, and write nothing.

#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"
#include "labeling/soft_label.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::test_support::RunProcess;

namespace seereach {
namespace {

// One small simulated session and its reconstruction, shared by the tests.
class BeliefLabelCli : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    tmp_ = new test_support::TempDir("seereach-belief-cli");
    const fs::path root = tmp_->path();
    for (const char* name : {"a", "b"}) {
      const auto sim = RunProcess({SEEREACH_BIN, "sim", "--bunches", "3", "--views-per-bunch", "4", "--seed",
                                   name[0] == 'a' ? "5" : "6", "--out", (root / name).string(), "--threads", "2"});
      ASSERT_EQ(sim.exit_code, 0) << sim.stderr_text;
      const auto tri =
          RunProcess({SEEREACH_BIN, "triangulate", (root / name).string(), "--out",
                      (root / (std::string(name) + "-recon")).string(), "--no-progress", "--threads", "2"});
      ASSERT_TRUE(tri.exit_code == 0 || tri.exit_code == 3) << tri.stderr_text;
    }
  }
  static void TearDownTestSuite() { delete tmp_; }

  static fs::path Root() { return tmp_->path(); }
  static inline test_support::TempDir* tmp_ = nullptr;
};

test_support::ProcessResult Belief(const fs::path& session, const fs::path& recon, const fs::path& out,
                                   const std::vector<std::string>& extra = {}) {
  std::vector<std::string> argv = {SEEREACH_BIN,   "belief", session.string(), "--recon",
                                   recon.string(), "--out",  out.string(),     "--no-progress"};
  if (std::find(extra.begin(), extra.end(), "--samples") == extra.end()) {
    argv.insert(argv.end(), {"--samples", "256"});
  }
  argv.insert(argv.end(), extra.begin(), extra.end());
  return RunProcess(argv);
}

test_support::ProcessResult Label(const fs::path& session, const fs::path& belief, const fs::path& out,
                                  const std::vector<std::string>& extra = {}) {
  std::vector<std::string> argv = {SEEREACH_BIN,    "label", session.string(), "--belief",
                                   belief.string(), "--out", out.string(),     "--no-progress"};
  argv.insert(argv.end(), extra.begin(), extra.end());
  return RunProcess(argv);
}

TEST_F(BeliefLabelCli, RunsEndToEndAndIsIdenticalForAnyThreadCount) {
  const fs::path s = Root() / "a", r = Root() / "a-recon";
  const auto one = Belief(s, r, Root() / "belief1", {"--threads", "1", "--keep-samples"});
  ASSERT_EQ(one.exit_code, 0) << one.stderr_text;
  EXPECT_NE(one.stdout_text.find("view x bunch entries"), std::string::npos) << one.stdout_text;
  const auto two = Belief(s, r, Root() / "belief2", {"--threads", "2", "--keep-samples"});
  ASSERT_EQ(two.exit_code, 0) << two.stderr_text;
  for (const char* f : {"belief.json", "samples.bin"}) {
    EXPECT_EQ(ReadFileBytes(Root() / "belief1" / f), ReadFileBytes(Root() / "belief2" / f)) << f;
  }
  const Json belief = ReadJsonFile(Root() / "belief1" / "belief.json");
  EXPECT_EQ(belief["inputs"]["reconstruction_dir"], "../a-recon");
  ASSERT_GT(belief["entries"].size(), 0u);
  // samples.bin follows the layout of docs/belief.md: walk it entry by entry.
  {
    const std::string bin = ReadFileBytes(Root() / "belief1" / "samples.bin");
    auto u32 = [&](size_t at) {
      uint32_t v;
      std::memcpy(&v, bin.data() + at, 4);
      return v;
    };
    auto i64 = [&](size_t at) {
      int64_t v;
      std::memcpy(&v, bin.data() + at, 8);
      return v;
    };
    ASSERT_GE(bin.size(), 32u);
    EXPECT_EQ(bin.substr(0, 8), "SRBELIEF");
    EXPECT_EQ(u32(8), 1u);
    ASSERT_EQ(u32(12), belief["entries"].size());
    const size_t K = u32(16);
    EXPECT_EQ(K, 256u);
    size_t at = 32;
    for (const Json& e : belief["entries"]) {
      ASSERT_LE(at + 24, bin.size());
      EXPECT_EQ(i64(at), e["view_id"].get<int64_t>());
      EXPECT_EQ(i64(at + 8), e["bunch_instance_id"].get<int64_t>());
      const size_t n = u32(at + 16);
      ASSERT_EQ(n, e["leaves"].size());
      for (size_t j = 0; j < n; ++j) EXPECT_EQ(i64(at + 24 + 8 * j), e["leaves"][j]["leaf_instance_id"].get<int64_t>());
      // The combined signs count to the belief's counts.
      const size_t signs = at + 24 + 8 * n + 48 * K;
      int plus = 0, minus = 0;
      for (size_t k = 0; k < K; ++k) {
        plus += bin[signs + k] == 1;
        minus += bin[signs + k] == -1;
      }
      EXPECT_EQ(plus, e["counts"]["plus"].get<int>());
      EXPECT_EQ(minus, e["counts"]["minus"].get<int>());
      at += 24 + 8 * n + K * (49 + 58 * n);
    }
    EXPECT_EQ(at, bin.size());
  }

  const auto label = Label(s, Root() / "belief1", Root() / "labels1");
  ASSERT_EQ(label.exit_code, 0) << label.stderr_text;
  const auto label2 = Label(s, Root() / "belief2", Root() / "labels2", {"--threads", "2"});
  ASSERT_EQ(label2.exit_code, 0) << label2.stderr_text;
  for (const char* f : {"labels.jsonl", "labels.csv", "label_summary.json"}) {
    EXPECT_EQ(ReadFileBytes(Root() / "labels1" / f), ReadFileBytes(Root() / "labels2" / f)) << f;
  }
  const std::string jsonl = ReadFileBytes(Root() / "labels1" / "labels.jsonl");
  const size_t lines = static_cast<size_t>(std::count(jsonl.begin(), jsonl.end(), '\n'));
  EXPECT_EQ(lines, belief["entries"].size());
  const std::string csv = ReadFileBytes(Root() / "labels1" / "labels.csv");
  EXPECT_EQ(static_cast<size_t>(std::count(csv.begin(), csv.end(), '\n')), lines + 1);
  const Json summary = ReadJsonFile(Root() / "labels1" / "label_summary.json");
  EXPECT_EQ(summary["session_provenance"], ReadJsonFile(s / "session.json")["provenance"]);
  EXPECT_EQ(summary["counts"]["labels"].get<size_t>(), lines);
  // No absolute paths in any output.
  for (const fs::path& f : {Root() / "belief1" / "belief.json", Root() / "labels1" / "labels.jsonl",
                            Root() / "labels1" / "label_summary.json", Root() / "labels1" / "labels.csv"}) {
    EXPECT_EQ(ReadFileBytes(f).find(Root().string()), std::string::npos) << f;
  }

  // --inflate-cov recomputes through the recorded reconstruction: the
  // belief widens, so the summed uncertainty does not fall.
  const auto inflated = Label(s, Root() / "belief1", Root() / "labels-inflated", {"--inflate-cov", "16"});
  ASSERT_EQ(inflated.exit_code, 0) << inflated.stderr_text;
  const Json wide = ReadJsonFile(Root() / "labels-inflated" / "label_summary.json");
  EXPECT_TRUE(wide["options"]["belief_recomputed"].get<bool>());
  EXPECT_EQ(wide["belief_options"]["inflate_cov"], 16.0);
  auto total_u = [](const fs::path& dir) {
    double u = 0;
    for (const SoftLabel& l : ReadLabels(dir)) u += l.u;
    return u;
  };
  EXPECT_GT(total_u(Root() / "labels-inflated"), total_u(Root() / "labels1"));
}

TEST_F(BeliefLabelCli, OccluderModelFlagRoundTrip) {
  const fs::path s = Root() / "a", r = Root() / "a-recon";
  // Default: the depth outline, recorded in the belief and every label.
  const auto outline = Belief(s, r, Root() / "belief-outline");
  ASSERT_EQ(outline.exit_code, 0) << outline.stderr_text;
  const Json outline_options = ReadJsonFile(Root() / "belief-outline" / "belief.json")["options"];
  EXPECT_EQ(outline_options["occluder_model"], "depth_outline");
  EXPECT_EQ(outline_options["leaf_clearance_m"], 0.01);
  ASSERT_EQ(Label(s, Root() / "belief-outline", Root() / "labels-outline").exit_code, 0);
  for (const SoftLabel& l : ReadLabels(Root() / "labels-outline")) EXPECT_EQ(l.occluder_model, "depth_outline");
  const auto poly = Belief(s, r, Root() / "belief-poly", {"--occluder-model", "lobed_polygon"});
  ASSERT_EQ(poly.exit_code, 0) << poly.stderr_text;
  EXPECT_EQ(ReadJsonFile(Root() / "belief-poly" / "belief.json")["options"]["occluder_model"], "lobed_polygon");
  const auto disk = Belief(s, r, Root() / "belief-disk", {"--occluder-model", "disk"});
  ASSERT_EQ(disk.exit_code, 0) << disk.stderr_text;
  EXPECT_EQ(ReadJsonFile(Root() / "belief-disk" / "belief.json")["options"]["occluder_model"], "disk");
  ASSERT_EQ(Label(s, Root() / "belief-poly", Root() / "labels-poly").exit_code, 0);
  ASSERT_EQ(Label(s, Root() / "belief-disk", Root() / "labels-disk").exit_code, 0);
  for (const SoftLabel& l : ReadLabels(Root() / "labels-poly")) EXPECT_EQ(l.occluder_model, "lobed_polygon");
  for (const SoftLabel& l : ReadLabels(Root() / "labels-disk")) EXPECT_EQ(l.occluder_model, "disk");
  EXPECT_EQ(ReadJsonFile(Root() / "labels-disk" / "label_summary.json")["belief_options"]["occluder_model"], "disk");
  // label --occluder-model with another model than the belief's recomputes
  // it from the reconstruction: the labels are those of a belief made with
  // that model, byte for byte.
  const auto relabel =
      Label(s, Root() / "belief-disk", Root() / "labels-relabel", {"--occluder-model", "lobed_polygon"});
  ASSERT_EQ(relabel.exit_code, 0) << relabel.stderr_text;
  EXPECT_EQ(ReadFileBytes(Root() / "labels-relabel" / "labels.jsonl"),
            ReadFileBytes(Root() / "labels-poly" / "labels.jsonl"));
  EXPECT_TRUE(
      ReadJsonFile(Root() / "labels-relabel" / "label_summary.json")["options"]["belief_recomputed"].get<bool>());
  // An unknown model is a usage error.
  EXPECT_EQ(Belief(s, r, Root() / "belief-bad", {"--occluder-model", "polygon"}).exit_code, 2);
  EXPECT_FALSE(fs::exists(Root() / "belief-bad"));
}

TEST_F(BeliefLabelCli, MissingLeafKeypointIsAnErrorOrARecordedFallback) {
  const fs::path s = Root() / "a", r = Root() / "a-recon-no-tip";
  fs::create_directories(r);
  for (const auto& e : fs::directory_iterator(Root() / "a-recon")) fs::copy(e.path(), r / e.path().filename());
  Json recon = ReadJsonFile(r / "reconstruction.json");
  // Drop the tip track of the first reconstructed leaf.
  const int64_t leaf = recon["leaves"][0]["instance_id"].get<int64_t>();
  Json& tracks = recon["tracks"];
  size_t before = tracks.size();
  for (size_t i = 0; i < tracks.size(); ++i) {
    const Json& t = tracks[i];
    if (t["category"] == "leaf" && t["instance_id"] == leaf && t["keypoint"] == "tip") {
      tracks.erase(i);
      break;
    }
  }
  ASSERT_EQ(tracks.size(), before - 1);
  WriteJsonFile(r / "reconstruction.json", recon);
  // The lobed polygon needs the keypoints (the depth outline does not).
  const auto refused = Belief(s, r, Root() / "belief-no-tip", {"--occluder-model", "lobed_polygon"});
  EXPECT_EQ(refused.exit_code, 1);
  EXPECT_NE(refused.stderr_text.find("leaf " + std::to_string(leaf)), std::string::npos) << refused.stderr_text;
  EXPECT_NE(refused.stderr_text.find("'tip'"), std::string::npos) << refused.stderr_text;
  EXPECT_FALSE(fs::exists(Root() / "belief-no-tip"));
  // With the fallback the leaf is judged by the disk, and the labels say so.
  const auto fallback =
      Belief(s, r, Root() / "belief-fallback", {"--occluder-model", "lobed_polygon", "--occluder-fallback"});
  ASSERT_EQ(fallback.exit_code, 0) << fallback.stderr_text;
  const auto label = Label(s, Root() / "belief-fallback", Root() / "labels-fallback");
  ASSERT_EQ(label.exit_code, 0) << label.stderr_text;
  const Json warnings =
      ReadJsonFile(Root() / "labels-fallback" / "label_summary.json")["belief_options"]["occluder_warnings"];
  int found = 0;
  for (const Json& w : warnings) {
    const std::string text = w.get<std::string>();
    if (text.find("leaf " + std::to_string(leaf) + ": no 'tip'") != std::string::npos) {
      ++found;
      EXPECT_NE(text.find("disk"), std::string::npos) << text;
    }
  }
  EXPECT_EQ(found, 1) << warnings.dump();
  EXPECT_NE(label.stdout_text.find("warning: leaf " + std::to_string(leaf)), std::string::npos) << label.stdout_text;
}

TEST_F(BeliefLabelCli, ReconstructionOfAnotherSessionIsRejected) {
  const fs::path out = Root() / "belief-mismatch";
  const auto r = Belief(Root() / "a", Root() / "b-recon", out);
  EXPECT_EQ(r.exit_code, 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("b-recon/reconstruction.json"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("/session_id"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(BeliefLabelCli, BeliefWithAMissingFieldIsRejected) {
  const fs::path belief_dir = Root() / "belief-broken";
  ASSERT_EQ(Belief(Root() / "a", Root() / "a-recon", belief_dir).exit_code, 0);
  Json belief = ReadJsonFile(belief_dir / "belief.json");
  belief["entries"][0].erase("counts");
  WriteJsonFile(belief_dir / "belief.json", belief);
  const fs::path out = Root() / "labels-broken";
  const auto r = Label(Root() / "a", belief_dir, out);
  EXPECT_EQ(r.exit_code, 1) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("belief.json"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("counts"), std::string::npos) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("/entries/0"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(out));
  // A belief of another session is rejected too.
  const auto other = Label(Root() / "b", Root() / "belief1", out);
  EXPECT_EQ(other.exit_code, 1) << other.stderr_text;
  EXPECT_FALSE(fs::exists(out));
}

// A session associated without identity: its bunch ids are association
// track ids, so the audit matches them to the truth by cut point position
// (the library's AuditOptions::match_by_position, also run's
// audit.match_by_position).
TEST_F(BeliefLabelCli, AuditMatchesBunchesByPositionForSessionsWithoutIdentity) {
  const fs::path c = Root() / "c";
  ASSERT_EQ(RunProcess({SEEREACH_BIN, "sim", "--bunches", "3", "--views-per-bunch", "4", "--seed", "7", "--no-identity",
                        "--out", c.string(), "--threads", "2"})
                .exit_code,
            0);
  const auto tri =
      RunProcess({SEEREACH_BIN, "triangulate", c.string(), "--out", (Root() / "c-recon").string(), "--no-progress"});
  ASSERT_TRUE(tri.exit_code == 0 || tri.exit_code == 3) << tri.stderr_text;
  ASSERT_EQ(Belief(c, Root() / "c-recon", Root() / "c-belief", {"--occluder-model", "lobed_polygon"}).exit_code, 0);
  ASSERT_EQ(Label(c, Root() / "c-belief", Root() / "c-labels").exit_code, 0);
  auto audit = [&](const std::string& out, std::vector<std::string> extra) {
    std::vector<std::string> args = {
        SEEREACH_BIN,           "audit", c.string(), "--labels", (Root() / "c-labels").string(), "--out",
        (Root() / out).string()};
    args.insert(args.end(), extra.begin(), extra.end());
    return RunProcess(args);
  };
  const auto no_recon = audit("audit-no-recon", {"--match-by-position"});
  EXPECT_EQ(no_recon.exit_code, 2);
  EXPECT_NE(no_recon.stderr_text.find("needs each session's reconstruction"), std::string::npos)
      << no_recon.stderr_text;
  EXPECT_FALSE(fs::exists(Root() / "audit-no-recon"));
  const std::string recon = (Root() / "c-recon").string();
  ASSERT_EQ(audit("audit-by-id", {"--recon", recon}).exit_code, 0);
  const auto matched = audit("audit-matched", {"--recon", recon, "--match-by-position"});
  ASSERT_EQ(matched.exit_code, 0) << matched.stderr_text;
  const Json by_id = ReadJsonFile(Root() / "audit-by-id" / "audit.json");
  const Json by_position = ReadJsonFile(Root() / "audit-matched" / "audit.json");
  EXPECT_EQ(by_position.at("counts").at("with_truth"), by_position.at("counts").at("labels"));
  // Association ids are not the simulator's: matching changes what the truth says.
  EXPECT_NE(by_id.at("calibration"), by_position.at("calibration"));
}

TEST_F(BeliefLabelCli, NegativeBandIsAUsageErrorAndWritesNothing) {
  const fs::path belief_dir = Root() / "belief-band";
  ASSERT_EQ(Belief(Root() / "a", Root() / "a-recon", belief_dir).exit_code, 0);
  const fs::path out = Root() / "labels-band";
  const auto r = Label(Root() / "a", belief_dir, out, {"--band-eps", "-0.1"});
  EXPECT_EQ(r.exit_code, 2) << r.stderr_text;
  EXPECT_NE(r.stderr_text.find("--band-eps must be at least 0, not '-0.1'"), std::string::npos) << r.stderr_text;
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(BeliefLabelCli, InvalidOptionsAreUsageErrors) {
  for (const auto& args : std::vector<std::vector<std::string>>{
           {"--samples", "0"}, {"--inflate-cov", "0"}, {"--target", "leaf"}, {"--target-radius-m", "-1"}}) {
    const fs::path out = Root() / "belief-usage";
    const auto r = Belief(Root() / "a", Root() / "a-recon", out, args);
    EXPECT_EQ(r.exit_code, 2) << args[0] << ": " << r.stderr_text;
    EXPECT_FALSE(fs::exists(out)) << args[0];
  }
}

}  // namespace
}  // namespace seereach
