// The audit report in a real browser: a small simulated session goes
// through sim -> triangulate -> belief -> label -> audit (the executable),
// then headless Chromium (Debian `chromium`) opens index.html from its
// folder with the network off. Checks: no console errors (a page with a
// deliberate error shows the check can fail), the plots drew their marks,
// the crops loaded, and a screenshot that is a non-blank PNG, kept beside
// the test's output (audit_browser_test_output/ in the working directory).

#include <cstdlib>
#include <filesystem>
#include <regex>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;
using seereach::test_support::ProcessResult;
using seereach::test_support::RunProcess;

namespace {

std::string FindChromium() {
  for (const char* candidate : {"/usr/bin/chromium", "/usr/bin/chromium-browser"}) {
    if (fs::exists(candidate)) return candidate;
  }
  return "";
}

// Headless Chromium with a private profile, no network, console messages
// on stderr.
ProcessResult RunChromium(const std::string& chromium, const fs::path& profile, std::vector<std::string> args) {
  std::vector<std::string> argv = {chromium,
                                   "--headless",
                                   "--no-sandbox",
                                   "--disable-gpu",
                                   "--no-first-run",
                                   "--disable-extensions",
                                   "--disable-background-networking",
                                   "--proxy-server=127.0.0.1:9",  // any network request would fail
                                   "--user-data-dir=" + profile.string(),
                                   "--enable-logging=stderr",
                                   "--v=0"};
  argv.insert(argv.end(), args.begin(), args.end());
  return RunProcess(argv);
}

// Console errors and failed loads as Chromium logs them.
std::vector<std::string> ConsoleProblems(const std::string& log) {
  std::vector<std::string> problems;
  std::istringstream in(log);
  std::string line;
  while (std::getline(in, line)) {
    if (line.find("CONSOLE") != std::string::npos || line.find("Uncaught") != std::string::npos ||
        line.find("Failed to load resource") != std::string::npos ||
        line.find("ERR_FILE_NOT_FOUND") != std::string::npos) {
      problems.push_back(line);
    }
  }
  return problems;
}

size_t Count(const std::string& text, const std::string& needle) {
  size_t n = 0;
  for (size_t pos = text.find(needle); pos != std::string::npos; pos = text.find(needle, pos + 1)) ++n;
  return n;
}

TEST(AuditBrowser, ReportRendersOfflineWithoutConsoleErrors) {
  const std::string chromium = FindChromium();
  if (chromium.empty()) GTEST_SKIP() << "chromium is not installed (apt-get install chromium; scripts/install-deps)";

  seereach::test_support::TempDir tmp("audit-browser");
  const std::string session = (tmp.path() / "session").string();
  const std::string recon = (tmp.path() / "recon").string();
  const std::string belief = (tmp.path() / "belief").string();
  const std::string labels = (tmp.path() / "labels").string();
  const fs::path report = tmp.path() / "report";
  const std::vector<std::vector<std::string>> chain = {
      {SEEREACH_BIN, "sim", "--bunches", "3", "--views-per-bunch", "4", "--width", "320", "--height", "240", "--seed",
       "3", "--out", session},
      {SEEREACH_BIN, "triangulate", session, "--out", recon, "--occluded-sigma-scale", "1", "--no-progress"},
      {SEEREACH_BIN, "belief", session, "--recon", recon, "--out", belief, "--samples", "256"},
      {SEEREACH_BIN, "label", session, "--belief", belief, "--out", labels},
      {SEEREACH_BIN, "audit", session, "--labels", labels, "--recon", recon, "--belief", belief, "--out",
       report.string()}};
  for (const auto& argv : chain) {
    const ProcessResult r = RunProcess(argv);
    ASSERT_TRUE(r.exit_code == 0 || r.exit_code == 3) << argv[1] << ": " << r.stderr_text << r.stdout_text;
  }
  ASSERT_TRUE(fs::exists(report / "index.html"));

  const fs::path out_dir = fs::current_path() / "audit_browser_test_output";
  fs::create_directories(out_dir);
  const std::string url = "file://" + (report / "index.html").string();

  const ProcessResult dom =
      RunChromium(chromium, tmp.path() / "profile-dom", {"--window-size=1280,2000", "--dump-dom", url});
  ASSERT_EQ(dom.exit_code, 0) << dom.stderr_text;
  const std::vector<std::string> problems = ConsoleProblems(dom.stderr_text);
  EXPECT_TRUE(problems.empty()) << problems.front();
  // The DOM after rendering: every plot is there and drew marks.
  const std::string& html = dom.stdout_text;
  const size_t plots = Count(html, "class=\"plot\"");
  EXPECT_GE(plots, 10u) << html.substr(0, 2000);
  EXPECT_GE(Count(html, "<circle class=\"mark\""), 12u);  // d vs d*, reliability, u plots
  EXPECT_GE(Count(html, "<rect class=\"mark\""), 10u);    // histograms and bars
  EXPECT_GE(Count(html, "<image class=\"mark\""), 1u);    // a crop
  EXPECT_GE(Count(html, "<ellipse class=\"mark\""), 1u);  // a 2-sigma ellipse
  EXPECT_NE(html.find("id=\"calibration\""), std::string::npos);
  fs::copy_file(report / "index.html", out_dir / "index.html", fs::copy_options::overwrite_existing);

  const fs::path screenshot = out_dir / "audit_report.png";
  fs::remove(screenshot);
  const ProcessResult shot =
      RunChromium(chromium, tmp.path() / "profile-shot",
                  {"--window-size=1280,2400", "--hide-scrollbars", "--screenshot=" + screenshot.string(), url});
  ASSERT_EQ(shot.exit_code, 0) << shot.stderr_text;
  ASSERT_TRUE(fs::exists(screenshot)) << shot.stderr_text;
  const cv::Mat image = cv::imread(screenshot.string(), cv::IMREAD_COLOR);
  ASSERT_FALSE(image.empty());
  EXPECT_EQ(image.cols, 1280);
  cv::Scalar mean, sd;
  cv::meanStdDev(image, mean, sd);
  EXPECT_GT(sd[0] + sd[1] + sd[2], 30.0) << "screenshot looks blank";
}

TEST(AuditBrowser, ConsoleErrorCheckCanFail) {
  const std::string chromium = FindChromium();
  if (chromium.empty()) GTEST_SKIP() << "chromium is not installed";
  seereach::test_support::TempDir tmp("audit-browser");
  const fs::path page = tmp.path() / "broken.html";
  seereach::AtomicWriteFile(page,
                            "<!DOCTYPE html><html><body><img src=\"missing.png\"><script>noSuchFunction();</script>"
                            "</body></html>\n");
  const ProcessResult r = RunChromium(chromium, tmp.path() / "profile", {"--dump-dom", "file://" + page.string()});
  ASSERT_EQ(r.exit_code, 0) << r.stderr_text;
  EXPECT_FALSE(ConsoleProblems(r.stderr_text).empty()) << r.stderr_text;
}

}  // namespace
