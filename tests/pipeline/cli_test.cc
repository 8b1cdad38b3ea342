// End-to-end tests of the seereach executable's commands: help, version,
// usage errors, validate and info on the shipped sample session. Expected
// counts are computed here from the sample's own files.

#include <stdlib.h>

#include <filesystem>
#include <map>
#include <set>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/json.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::ProcessResult;

const fs::path kSample = fs::path(SEEREACH_SOURCE_DIR) / "data" / "sample_session";

ProcessResult Seereach(std::vector<std::string> args) {
  args.insert(args.begin(), SEEREACH_BIN);
  ProcessResult r = test_support::RunProcess(args);
  EXPECT_EQ(r.signal, 0) << r.stderr_text;
  return r;
}

bool Contains(const std::string& text, const std::string& part) { return text.find(part) != std::string::npos; }

using test_support::TempDir;

TEST(Cli, HelpListsCommandsAndExitCodes) {
  const ProcessResult r = Seereach({"help"});
  EXPECT_EQ(r.exit_code, 0);
  for (const char* part : {"usage: seereach <command>", "validate", "info", "exit codes", "2 usage error"}) {
    EXPECT_TRUE(Contains(r.stdout_text, part)) << part << "\n" << r.stdout_text;
  }
  EXPECT_EQ(Seereach({"--help"}).stdout_text, r.stdout_text);
}

TEST(Cli, NoCommandIsAUsageErrorThatShowsTheCommands) {
  const ProcessResult r = Seereach({});
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_TRUE(Contains(r.stdout_text, "validate")) << r.stdout_text;
}

TEST(Cli, HelpOfOneCommandShowsItsOptions) {
  const ProcessResult r = Seereach({"help", "validate"});
  EXPECT_EQ(r.exit_code, 0);
  for (const char* part : {"session", "--report", "--no-files", "--threads", "--log-level"}) {
    EXPECT_TRUE(Contains(r.stdout_text, part)) << part << "\n" << r.stdout_text;
  }
  EXPECT_EQ(Seereach({"validate", "--help"}).stdout_text, r.stdout_text);
  const ProcessResult info = Seereach({"help", "info"});
  EXPECT_EQ(info.exit_code, 0);
  EXPECT_TRUE(Contains(info.stdout_text, "--json")) << info.stdout_text;
}

TEST(Cli, HelpOptionsListsStageOptionsAndTheirSchema) {
  const ProcessResult belief = Seereach({"help", "options", "belief"});
  EXPECT_EQ(belief.exit_code, 0) << belief.stderr_text;
  for (const char* part : {"options.belief ", "samples  --samples", "occluder_model  --occluder-model",
                           "partial_leaves  --partial-leaves,!--no-partial-leaves"}) {
    EXPECT_TRUE(Contains(belief.stdout_text, part)) << part << "\n" << belief.stdout_text;
  }
  EXPECT_FALSE(Contains(belief.stdout_text, "options.triangulate")) << belief.stdout_text;
  // A stage command's help names each flag's configuration key.
  EXPECT_TRUE(Contains(Seereach({"help", "belief"}).stdout_text, "(key belief.samples)"));
  const ProcessResult schema = Seereach({"help", "options", "--schema"});
  EXPECT_EQ(schema.exit_code, 0);
  EXPECT_EQ(Json::parse(schema.stdout_text),
            ReadJsonFile(fs::path(SEEREACH_SOURCE_DIR) / "schemas" / "pipeline_config.schema.json"));
  const ProcessResult unknown = Seereach({"help", "options", "nosuch"});
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_TRUE(Contains(unknown.stderr_text, "no stage 'nosuch'")) << unknown.stderr_text;
}

TEST(Cli, Version) {
  const ProcessResult r = Seereach({"--version"});
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_EQ(r.stdout_text, std::string("seereach ") + SEEREACH_VERSION + "\n");
}

TEST(Cli, UsageErrorsExitTwo) {
  const ProcessResult unknown = Seereach({"frobnicate"});
  EXPECT_EQ(unknown.exit_code, 2);
  EXPECT_TRUE(Contains(unknown.stderr_text, "usage error")) << unknown.stderr_text;
  const ProcessResult help_unknown = Seereach({"help", "frobnicate"});
  EXPECT_EQ(help_unknown.exit_code, 2);
  EXPECT_TRUE(Contains(help_unknown.stderr_text, "unknown command 'frobnicate'"));
  EXPECT_EQ(Seereach({"validate"}).exit_code, 2);  // session is required
  EXPECT_EQ(Seereach({"validate", "--threads", "-1", kSample.string()}).exit_code, 2);
  EXPECT_EQ(Seereach({"validate", "--log-level", "loud", kSample.string()}).exit_code, 2);
  EXPECT_EQ(Seereach({"info", kSample.string(), "--bogus"}).exit_code, 2);
}

// The libtorch commands parse in `seereach` exactly as in `seereach-torch`
// (pipeline/torch_commands.h): the same help, the same usage errors.
TEST(Cli, TheLibtorchCommandsParseAsInSeereachTorch) {
  if (!SEEREACH_HAS_TORCH) GTEST_SKIP() << "built without libtorch (SEEREACH_TORCH=OFF): no seereach-torch";
  const std::string torch = (fs::path(SEEREACH_BIN).parent_path() / "seereach-torch").string();
  for (const std::vector<std::string>& args :
       std::vector<std::vector<std::string>>{{"help"},
                                             {"help", "train"},
                                             {"export", "--help"},
                                             {"experiment", "--help"},
                                             {"train", "--bench-size", "x"},
                                             {"experiment", "--config", "c.yaml"},
                                             {"export", "model"}}) {
    const ProcessResult light = Seereach(args);
    std::vector<std::string> torch_args = args;
    torch_args.insert(torch_args.begin(), torch);
    const ProcessResult full = test_support::RunProcess(torch_args);
    EXPECT_EQ(light.exit_code, full.exit_code) << args[0];
    EXPECT_EQ(light.stdout_text, full.stdout_text) << args[0];
    EXPECT_EQ(light.stderr_text, full.stderr_text) << args[0];
  }
  EXPECT_TRUE(Contains(Seereach({"help"}).stdout_text, "experiment"));
}

TEST(Cli, ValidateSampleSucceeds) {
  const Json session = ReadJsonFile(kSample / "session.json");
  const Json annotations = ReadJsonFile(kSample / "annotations.json");
  const size_t views = session["views"].size();
  const ProcessResult r = Seereach({"validate", kSample.string()});
  EXPECT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_FALSE(Contains(r.stderr_text, "error:")) << r.stderr_text;
  const std::string expected = "valid: " + std::to_string(session["cameras"].size()) + " cameras, " +
                               std::to_string(views) + " views, " + std::to_string(annotations["annotations"].size()) +
                               " annotations; " + std::to_string(views) + " images and " + std::to_string(views) +
                               " depth maps decoded; 0 errors, 0 warnings";
  EXPECT_TRUE(Contains(r.stdout_text, expected)) << r.stdout_text;
  EXPECT_EQ(Seereach({"validate", "--threads", "3", kSample.string()}).stdout_text, r.stdout_text);
}

TEST(Cli, ValidateBadSessionExitsOneAndWritesReport) {
  TempDir tmp;
  const fs::path session = tmp.path() / "s";
  fs::copy(kSample, session, fs::copy_options::recursive);
  fs::remove(session / "images" / "000002.png");
  const fs::path report = tmp.path() / "report.json";
  const ProcessResult r = Seereach({"validate", session.string(), "--report", report.string()});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.stderr_text, "view 2: field /views/1/image")) << r.stderr_text;
  EXPECT_TRUE(Contains(r.stdout_text, "INVALID")) << r.stdout_text;
  const Json j = ReadJsonFile(report);
  EXPECT_EQ(j["valid"], false);
  ASSERT_EQ(j["errors"].size(), 1u);
  EXPECT_EQ(j["errors"][0]["item"], "view 2");
  EXPECT_EQ(j["errors"][0]["field"], "/views/1/image");
  EXPECT_EQ(j["errors"][0]["file"], (session / "session.json").string());
  // --no-files checks the JSON only, so the missing image is not seen.
  EXPECT_EQ(Seereach({"validate", "--no-files", session.string()}).exit_code, 0);
}

// The sample's per-category counts, computed from annotations.json.
struct Expected {
  int annotations = 0, visible = 0, occluded = 0, without_identity = 0;
  std::set<int64_t> instances;
};

std::map<std::string, Expected> CountAnnotations(const Json& a) {
  std::map<int64_t, std::string> names;
  for (const Json& c : a["categories"]) names[c["id"].get<int64_t>()] = c["name"].get<std::string>();
  std::map<std::string, Expected> out;
  for (const Json& an : a["annotations"]) {
    Expected& e = out[names.at(an["category_id"].get<int64_t>())];
    ++e.annotations;
    if (an.contains("instance_id")) e.instances.insert(an["instance_id"].get<int64_t>());
    else ++e.without_identity;
    const Json& k = an["keypoints"];
    for (size_t i = 2; i < k.size(); i += 3) {
      e.visible += k[i].get<int>() == 2;
      e.occluded += k[i].get<int>() == 1;
    }
  }
  return out;
}

TEST(Cli, InfoTextMatchesTheSample) {
  const Json session = ReadJsonFile(kSample / "session.json");
  const auto expected = CountAnnotations(ReadJsonFile(kSample / "annotations.json"));
  const ProcessResult r = Seereach({"info", kSample.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_TRUE(Contains(r.stdout_text, "session " + session["session_id"].get<std::string>()));
  EXPECT_TRUE(Contains(r.stdout_text, "cameras: " + std::to_string(session["cameras"].size())));
  EXPECT_TRUE(Contains(r.stdout_text, "views: " + std::to_string(session["views"].size())));
  ASSERT_EQ(expected.size(), 2u);
  for (const auto& [name, e] : expected) {
    const std::string line = name + ": " + std::to_string(e.annotations) + " detections, " +
                             std::to_string(e.instances.size()) + " instances, keypoints " + std::to_string(e.visible) +
                             " visible / " + std::to_string(e.occluded) + " occluded";
    EXPECT_TRUE(Contains(r.stdout_text, line)) << line << "\n" << r.stdout_text;
  }
}

TEST(Cli, InfoJsonMatchesTheSample) {
  const Json session = ReadJsonFile(kSample / "session.json");
  const auto expected = CountAnnotations(ReadJsonFile(kSample / "annotations.json"));
  const ProcessResult r = Seereach({"info", "--json", kSample.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  const Json j = ParseJson(r.stdout_text, "info stdout");
  EXPECT_EQ(j["session_id"], session["session_id"]);
  EXPECT_EQ(j["instruction"], session["instruction"]);
  EXPECT_EQ(j["source"], session["provenance"]["source"]);
  EXPECT_EQ(j["cameras"], session["cameras"].size());
  EXPECT_EQ(j["views"], session["views"].size());
  // Depth statistics from the depth maps themselves.
  int with_depth = 0;
  uint64_t valid = 0, total = 0;
  double lo = 1e9, hi = 0, t_min = 1e9, t_max = -1e9;
  for (const Json& v : session["views"]) {
    t_min = std::min(t_min, v["timestamp_s"].get<double>());
    t_max = std::max(t_max, v["timestamp_s"].get<double>());
    if (!v.contains("depth")) continue;
    ++with_depth;
    const cv::Mat d = cv::imread((kSample / v["depth"].get<std::string>()).string(), cv::IMREAD_UNCHANGED);
    ASSERT_EQ(d.type(), CV_16UC1);
    const cv::Mat mask = d > 0;
    double mn = 0, mx = 0;
    cv::minMaxLoc(d, &mn, &mx, nullptr, nullptr, mask);
    lo = std::min(lo, mn);
    hi = std::max(hi, mx);
    valid += cv::countNonZero(d);
    total += d.total();
  }
  EXPECT_EQ(j["views_with_depth"], with_depth);
  EXPECT_DOUBLE_EQ(j["depth_coverage"].get<double>(), static_cast<double>(valid) / total);
  EXPECT_DOUBLE_EQ(j["depth_min_m"].get<double>(), lo / 1000.0);
  EXPECT_DOUBLE_EQ(j["depth_max_m"].get<double>(), hi / 1000.0);
  EXPECT_DOUBLE_EQ(j["timestamp_span_s"].get<double>(), t_max - t_min);
  ASSERT_EQ(j["categories"].size(), expected.size());
  for (const auto& [name, e] : expected) {
    const Json& c = j["categories"][name];
    EXPECT_EQ(c["annotations"], e.annotations) << name;
    EXPECT_EQ(c["instances"], e.instances.size()) << name;
    EXPECT_EQ(c["without_identity"], e.without_identity) << name;
    EXPECT_EQ(c["visible_keypoints"], e.visible) << name;
    EXPECT_EQ(c["occluded_keypoints"], e.occluded) << name;
  }
}

TEST(Cli, InfoOnMissingSessionExitsOne) {
  const ProcessResult r = Seereach({"info", "/nonexistent/seereach-session"});
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_TRUE(Contains(r.stderr_text, "/nonexistent/seereach-session: session directory does not exist"))
      << r.stderr_text;
}

}  // namespace
}  // namespace seereach
