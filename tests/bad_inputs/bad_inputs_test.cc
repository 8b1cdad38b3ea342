// The bad-input suite: every case file in tests/bad_inputs/cases/ describes
// one malformed session (a base copied to a temporary directory, then a list
// of mutations), the seereach command to run on it, and what must happen:
// the exit code, strings that must appear on stderr (the file and the field
// or item at fault), and — always — that no file in the directory was
// created, changed or removed. See docs/validation.md for the case format.

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <map>
#include <set>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>

#include "core/atomic_file.h"
#include "core/image_io.h"
#include "core/json.h"
#include "core/rng.h"
#include "tests/support/subprocess.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kCasesDir = fs::path(SEEREACH_SOURCE_DIR) / "tests" / "bad_inputs" / "cases";
const fs::path kSampleSession = fs::path(SEEREACH_SOURCE_DIR) / "data" / "sample_session";

// A structural problem in a case file: the case, not seereach, is wrong.
class CaseError : public std::runtime_error {
 public:
  CaseError(const fs::path& file, const std::string& what)
      : std::runtime_error(file.filename().string() + ": " + what) {}
};

void RequireKeys(const Json& object, const std::set<std::string>& required, const std::set<std::string>& optional,
                 const fs::path& file, const std::string& where) {
  if (!object.is_object()) throw CaseError(file, where + " must be an object");
  for (const std::string& key : required) {
    if (!object.contains(key)) throw CaseError(file, where + " lacks \"" + key + "\"");
  }
  for (auto it = object.begin(); it != object.end(); ++it) {
    if (!required.count(it.key()) && !optional.count(it.key())) {
      throw CaseError(file, where + " has unknown key \"" + it.key() + "\"");
    }
  }
}

std::string RequireString(const Json& object, const std::string& key, const fs::path& file, const std::string& where) {
  if (!object.at(key).is_string() || object.at(key).get<std::string>().empty()) {
    throw CaseError(file, where + "/" + key + " must be a non-empty string");
  }
  return object.at(key).get<std::string>();
}

std::vector<std::string> RequireStringList(const Json& object, const std::string& key, const fs::path& file) {
  const Json& list = object.at(key);
  if (!list.is_array() || list.empty()) throw CaseError(file, key + " must be a non-empty array");
  std::vector<std::string> out;
  for (const Json& s : list) {
    if (!s.is_string() || s.get<std::string>().empty()) {
      throw CaseError(file, key + " must hold non-empty strings");
    }
    out.push_back(s.get<std::string>());
  }
  return out;
}

// Case files name files relative to the session, or with the prefix
// "{work}/" relative to the temporary directory that holds it (where setup
// commands write reconstructions, beliefs and labels); they must stay inside.
fs::path SessionFile(const fs::path& session, const Json& mutation, const fs::path& file, const std::string& where) {
  std::string rel = RequireString(mutation, "file", file, where);
  fs::path base = session;
  const std::string work_prefix = "{work}/";
  if (rel.rfind(work_prefix, 0) == 0) {
    rel = rel.substr(work_prefix.size());
    base = session.parent_path();
  }
  if (rel.empty() || fs::path(rel).is_absolute() || rel.find("..") != std::string::npos) {
    throw CaseError(file, where + "/file must be relative to the session or to {work}");
  }
  return base / rel;
}

Json ReadCaseJson(const fs::path& path, const fs::path& case_file, const std::string& where) {
  if (!fs::is_regular_file(path)) {
    throw CaseError(case_file, where + ": " + path.filename().string() + " is not in the base");
  }
  return Json::parse(ReadFileBytes(path));
}

std::string HexToBytes(const std::string& hex, const fs::path& file, const std::string& where) {
  if (hex.size() % 2 != 0) throw CaseError(file, where + "/hex must have an even length");
  std::string out;
  for (size_t i = 0; i < hex.size(); i += 2) {
    if (!std::isxdigit(static_cast<unsigned char>(hex[i])) || !std::isxdigit(static_cast<unsigned char>(hex[i + 1]))) {
      throw CaseError(file, where + "/hex has a non-hex digit");
    }
    out += static_cast<char>(std::stoi(hex.substr(i, 2), nullptr, 16));
  }
  return out;
}

void ApplyMutation(const fs::path& session, const Json& m, const fs::path& file, size_t index) {
  const std::string where = "mutations/" + std::to_string(index);
  if (!m.is_object() || !m.contains("op") || !m["op"].is_string()) {
    throw CaseError(file, where + " must be an object with a string \"op\"");
  }
  const std::string op = m["op"].get<std::string>();
  if (op == "patch") {
    // RFC 6902 JSON Patch on a JSON file of the base.
    RequireKeys(m, {"op", "file", "patch"}, {}, file, where);
    const fs::path path = SessionFile(session, m, file, where);
    if (!m["patch"].is_array() || m["patch"].empty()) {
      throw CaseError(file, where + "/patch must be a non-empty JSON Patch array");
    }
    Json doc = ReadCaseJson(path, file, where);
    try {
      doc = doc.patch(m["patch"]);
    } catch (const Json::exception& e) {
      throw CaseError(file, where + ": patch does not apply: " + e.what());
    }
    AtomicWriteFile(path, DumpJson(doc));
  } else if (op == "patch_line") {
    // JSON Patch on line `line` (1-based) of a JSON Lines file; the line is
    // written back compact, as seereach writes it.
    RequireKeys(m, {"op", "file", "line", "patch"}, {}, file, where);
    const fs::path path = SessionFile(session, m, file, where);
    if (!fs::is_regular_file(path)) throw CaseError(file, where + ": " + path.filename().string() + " is not there");
    if (!m["line"].is_number_unsigned() || m["line"].get<size_t>() < 1) {
      throw CaseError(file, where + "/line must be a positive integer");
    }
    std::vector<std::string> lines;
    {
      const std::string bytes = ReadFileBytes(path);
      size_t pos = 0;
      while (pos < bytes.size()) {
        const size_t end = std::min(bytes.find('\n', pos), bytes.size());
        lines.push_back(bytes.substr(pos, end - pos));
        pos = end + 1;
      }
    }
    const size_t line = m["line"].get<size_t>();
    if (line > lines.size()) throw CaseError(file, where + "/line is past the end of the file");
    try {
      lines[line - 1] = Json::parse(lines[line - 1]).patch(m["patch"]).dump();
    } catch (const Json::exception& e) {
      throw CaseError(file, where + ": patch does not apply: " + e.what());
    }
    std::string text;
    for (const std::string& l : lines) text += l + "\n";
    AtomicWriteFile(path, text);
  } else if (op == "raw_value") {
    // Replaces the value at `pointer` by raw bytes that JSON cannot hold:
    // NaN / Infinity tokens, invalid UTF-8.
    RequireKeys(m, {"op", "file", "pointer"}, {"text", "hex"}, file, where);
    if (m.contains("text") == m.contains("hex")) {
      throw CaseError(file, where + " needs exactly one of \"text\" and \"hex\"");
    }
    const fs::path path = SessionFile(session, m, file, where);
    Json doc = ReadCaseJson(path, file, where);
    const Json::json_pointer pointer(RequireString(m, "pointer", file, where));
    if (!doc.contains(pointer)) throw CaseError(file, where + "/pointer is not in the file");
    const std::string marker = "@@seereach-raw-value@@";
    doc[pointer] = marker;
    std::string text = DumpJson(doc);
    const std::string raw = m.contains("text") ? RequireString(m, "text", file, where)
                                               : HexToBytes(RequireString(m, "hex", file, where), file, where);
    text.replace(text.find("\"" + marker + "\""), marker.size() + 2, raw);
    AtomicWriteFile(path, text);
  } else if (op == "write_text") {
    RequireKeys(m, {"op", "file", "text"}, {}, file, where);
    if (!m["text"].is_string()) throw CaseError(file, where + "/text must be a string");
    AtomicWriteFile(SessionFile(session, m, file, where), m["text"].get<std::string>());
  } else if (op == "write_hex") {
    // Binary files (COLMAP .bin models) written byte by byte.
    RequireKeys(m, {"op", "file", "hex"}, {}, file, where);
    AtomicWriteFile(SessionFile(session, m, file, where),
                    HexToBytes(RequireString(m, "hex", file, where), file, where));
  } else if (op == "truncate") {
    RequireKeys(m, {"op", "file", "keep_bytes"}, {}, file, where);
    const fs::path path = SessionFile(session, m, file, where);
    const std::string bytes = ReadFileBytes(path);
    if (!m["keep_bytes"].is_number_unsigned() || m["keep_bytes"].get<size_t>() >= bytes.size()) {
      throw CaseError(file, where + "/keep_bytes must be smaller than the file");
    }
    AtomicWriteFile(path, std::string_view(bytes).substr(0, m["keep_bytes"].get<size_t>()));
  } else if (op == "random_bytes") {
    RequireKeys(m, {"op", "file", "count", "seed"}, {}, file, where);
    if (!m["count"].is_number_unsigned() || !m["seed"].is_number_unsigned()) {
      throw CaseError(file, where + ": count and seed must be non-negative integers");
    }
    Rng rng(m["seed"].get<uint64_t>());
    std::string bytes(m["count"].get<size_t>(), '\0');
    for (char& b : bytes) b = static_cast<char>(rng.UniformInt(256));
    AtomicWriteFile(SessionFile(session, m, file, where), bytes);
  } else if (op == "write_image") {
    // A well-formed image of the wrong kind (bit depth, channels, size).
    RequireKeys(m, {"op", "file", "width", "height", "channels", "bit_depth"}, {}, file, where);
    const int width = m["width"].get<int>(), height = m["height"].get<int>();
    const int channels = m["channels"].get<int>(), bits = m["bit_depth"].get<int>();
    if (width < 1 || height < 1 || channels < 1 || channels > 4 || (bits != 8 && bits != 16)) {
      throw CaseError(file, where + ": bad image geometry");
    }
    cv::Mat image(height, width, CV_MAKETYPE(bits == 8 ? CV_8U : CV_16U, channels));
    const double top = bits == 8 ? 255.0 : 4000.0;
    for (int r = 0; r < height; ++r) {
      for (int c = 0; c < width; ++c) {
        const double value = top * (r + c) / (width + height);
        for (int k = 0; k < channels; ++k) {
          if (bits == 8) image.ptr<uint8_t>(r)[c * channels + k] = static_cast<uint8_t>(value);
          else image.ptr<uint16_t>(r)[c * channels + k] = static_cast<uint16_t>(value);
        }
      }
    }
    WriteImageAtomic(SessionFile(session, m, file, where), image);
  } else if (op == "delete") {
    RequireKeys(m, {"op", "file"}, {}, file, where);
    const fs::path path = SessionFile(session, m, file, where);
    if (!fs::remove(path)) throw CaseError(file, where + ": file to delete is not in the base");
  } else {
    throw CaseError(file, where + ": unknown op \"" + op + "\"");
  }
}

std::string ReplaceAll(std::string text, const std::string& from, const std::string& to) {
  for (size_t pos = text.find(from); pos != std::string::npos; pos = text.find(from, pos + to.size())) {
    text.replace(pos, from.size(), to);
  }
  return text;
}

// Every regular file under `dir`, by relative path, with its bytes.
std::map<std::string, std::string> Snapshot(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    const std::string rel = fs::relative(entry.path(), dir).string();
    files[rel] = entry.is_regular_file() ? ReadFileBytes(entry.path()) : std::string("<dir>");
  }
  return files;
}

using test_support::TempDir;

std::vector<fs::path> FindCaseFiles() {
  std::vector<fs::path> files;
  if (fs::is_directory(kCasesDir)) {
    for (const auto& entry : fs::directory_iterator(kCasesDir)) {
      if (entry.path().extension() == ".json") files.push_back(entry.path());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

int CountErrorLines(const std::string& text) {
  int n = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t end = std::min(text.find('\n', pos), text.size());
    if (text.compare(pos, 7, "error: ") == 0) ++n;
    pos = end + 1;
  }
  return n;
}

class BadInputTest : public ::testing::TestWithParam<fs::path> {};

TEST_P(BadInputTest, FailsCleanlyAndTouchesNothing) {
  const fs::path case_file = GetParam();
  Json spec;
  try {
    spec = Json::parse(ReadFileBytes(case_file));
  } catch (const std::exception& e) {
    FAIL() << case_file << " is not valid JSON: " << e.what();
  }
  TempDir temp;
  const fs::path session = temp.path() / "session";
  std::vector<std::string> command;
  std::vector<std::string> expected;
  try {
    RequireKeys(spec, {"description", "base", "mutations", "command", "expect_exit", "expect_stderr"},
                {"expect_error_lines", "setup"}, case_file, "case");
    RequireString(spec, "description", case_file, "case");
    const std::string base = RequireString(spec, "base", case_file, "case");
    if (base == "sample_session") {
      fs::copy(kSampleSession, session, fs::copy_options::recursive);
    } else if (base == "empty") {
      fs::create_directory(session);
    } else {
      throw CaseError(case_file, "base must be \"sample_session\" or \"empty\"");
    }
    // Setup: seereach commands that make the later stages' inputs
    // (triangulate, belief, label) before the mutations spoil one of them.
    if (spec.contains("setup")) {
      if (!spec["setup"].is_array() || spec["setup"].empty()) {
        throw CaseError(case_file, "setup must be a non-empty array of commands");
      }
      for (size_t i = 0; i < spec["setup"].size(); ++i) {
        Json holder{{"command", spec["setup"][i]}};
        std::vector<std::string> setup = {SEEREACH_BIN};
        for (const std::string& arg : RequireStringList(holder, "command", case_file)) {
          setup.push_back(ReplaceAll(ReplaceAll(arg, "{session}", session.string()), "{work}", temp.path().string()));
        }
        const test_support::ProcessResult r = test_support::RunProcess(setup, temp.path());
        if (r.signal != 0 || (r.exit_code != 0 && r.exit_code != 3)) {
          throw CaseError(case_file, "setup/" + std::to_string(i) + " failed (exit " + std::to_string(r.exit_code) +
                                         "): " + r.stderr_text);
        }
      }
    }
    if (!spec["mutations"].is_array()) throw CaseError(case_file, "mutations must be an array");
    for (size_t i = 0; i < spec["mutations"].size(); ++i) {
      ApplyMutation(session, spec["mutations"][i], case_file, i);
    }
    if (!spec["expect_exit"].is_number_integer()) {
      throw CaseError(case_file, "expect_exit must be an integer");
    }
    if (spec.contains("expect_error_lines") && !spec["expect_error_lines"].is_number_unsigned()) {
      throw CaseError(case_file, "expect_error_lines must be a non-negative integer");
    }
    command.push_back(SEEREACH_BIN);
    for (const std::string& arg : RequireStringList(spec, "command", case_file)) {
      command.push_back(ReplaceAll(ReplaceAll(arg, "{session}", session.string()), "{work}", temp.path().string()));
    }
    for (const std::string& s : RequireStringList(spec, "expect_stderr", case_file)) {
      expected.push_back(ReplaceAll(ReplaceAll(s, "{session}", session.string()), "{work}", temp.path().string()));
    }
  } catch (const CaseError& e) {
    FAIL() << "malformed case file: " << e.what();
  }

  const auto before = Snapshot(temp.path());
  const test_support::ProcessResult run = test_support::RunProcess(command, temp.path());
  const auto after = Snapshot(temp.path());

  SCOPED_TRACE(spec["description"].get<std::string>());
  ASSERT_EQ(run.signal, 0) << "seereach was killed by signal " << run.signal << "\nstderr:\n" << run.stderr_text;
  EXPECT_EQ(run.exit_code, spec["expect_exit"].get<int>()) << "stderr:\n" << run.stderr_text;
  for (const std::string& s : expected) {
    EXPECT_NE(run.stderr_text.find(s), std::string::npos) << "stderr lacks \"" << s << "\"; stderr:\n"
                                                          << run.stderr_text;
  }
  if (spec.contains("expect_error_lines")) {
    EXPECT_EQ(CountErrorLines(run.stderr_text), spec["expect_error_lines"].get<int>()) << "stderr:\n"
                                                                                       << run.stderr_text;
  }
  EXPECT_EQ(run.stderr_text.find("internal check failed"), std::string::npos) << run.stderr_text;
  for (const auto& [path, bytes] : before) {
    auto it = after.find(path);
    if (it == after.end()) ADD_FAILURE() << "removed: " << path;
    else if (it->second != bytes) ADD_FAILURE() << "changed: " << path;
  }
  for (const auto& [path, bytes] : after) {
    if (!before.count(path)) ADD_FAILURE() << "created: " << path;
  }
}

std::string CaseName(const ::testing::TestParamInfo<fs::path>& info) {
  std::string name = info.param.stem().string();
  for (char& c : name) {
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  }
  return name;
}

INSTANTIATE_TEST_SUITE_P(Cases, BadInputTest, ::testing::ValuesIn(FindCaseFiles()), CaseName);

TEST(BadInputSuite, HasAtLeastThirtyCases) { EXPECT_GE(FindCaseFiles().size(), 30u); }

// The control: the unmutated base passes, so each case fails because of
// its mutations and not because of the base.
TEST(BadInputSuite, SampleSessionBaseIsValid) {
  TempDir temp;
  const fs::path session = temp.path() / "session";
  fs::copy(kSampleSession, session, fs::copy_options::recursive);
  const auto run = test_support::RunProcess({SEEREACH_BIN, "validate", session.string()}, temp.path());
  EXPECT_EQ(run.exit_code, 0) << run.stderr_text;
  EXPECT_EQ(CountErrorLines(run.stderr_text), 0) << run.stderr_text;
}

}  // namespace
}  // namespace seereach
