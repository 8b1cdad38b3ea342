// JSON reading errors name the file (and the field for NaN / Infinity),
// writing is deterministic, schema violations carry JSON pointers.

#include "core/json.h"

#include <stdlib.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <limits>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

std::vector<Issue> ParseIssues(const std::string& text, const std::string& file = "doc.json") {
  try {
    ParseJson(text, file);
  } catch (const InputError& e) {
    return e.issues();
  }
  ADD_FAILURE() << "expected InputError for: " << text;
  return {};
}

TEST(Json, SyntaxErrorNamesFileAndPosition) {
  const auto issues = ParseIssues("{\n  \"a\": [1, 2,\n", "broken.json");
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].file, "broken.json");
  EXPECT_NE(issues[0].message.find("invalid JSON"), std::string::npos);
  EXPECT_NE(issues[0].message.find("line 3"), std::string::npos) << issues[0].message;
  EXPECT_EQ(issues[0].message.find("[json.exception"), std::string::npos) << issues[0].message;
}

TEST(Json, EmptyAndNonUtf8Inputs) {
  auto issues = ParseIssues("", "empty.json");
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].message, "invalid JSON: file is empty");
  issues = ParseIssues("{\"a\": \"caf\xe9\"}", "latin1.json");
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].file, "latin1.json");
  EXPECT_NE(issues[0].message.find("UTF-8"), std::string::npos) << issues[0].message;
}

// A number beyond double's range is valid JSON that nlohmann refuses with
// another exception type than a syntax error (found by fuzz_belief): it is
// an InputError naming the file and the number, not an uncaught exception.
TEST(Json, NumbersBeyondADoubleAreInputErrors) {
  const auto issues = ParseIssues("{\"weight_sum\": 0.94022e2787688097}", "belief.json");
  ASSERT_EQ(issues.size(), 1u);
  EXPECT_EQ(issues[0].file, "belief.json");
  EXPECT_NE(issues[0].message.find("0.94022e2787688097"), std::string::npos) << issues[0].message;
  EXPECT_NE(issues[0].message.find("beyond the range of a double"), std::string::npos) << issues[0].message;
}

TEST(Json, Utf8ValidityFollowsTheStandard) {
  EXPECT_TRUE(IsValidUtf8(""));
  EXPECT_TRUE(IsValidUtf8("caf\xc3\xa9 \xe2\x82\xac \xf0\x9f\x8d\x87"));  // é, €, grapes
  EXPECT_FALSE(IsValidUtf8("caf\xe9"));                                   // Latin-1
  EXPECT_FALSE(IsValidUtf8("\xc0\xaf"));                                  // overlong '/'
  EXPECT_FALSE(IsValidUtf8("\xed\xa0\x80"));                              // a surrogate
  EXPECT_FALSE(IsValidUtf8("\xf4\x90\x80\x80"));                          // beyond U+10FFFF
  EXPECT_FALSE(IsValidUtf8("\xe2\x82"));                                  // truncated
  EXPECT_FALSE(IsValidUtf8("\x80\x80\x80\x80\x80\x80\x80"));              // continuation bytes only
}

TEST(Json, NonFiniteTokensAreReportedWithTheirPointers) {
  const auto issues = ParseIssues(
      R"({"views": [{"t": [0, NaN]}, {"t": [Infinity]}], "a/b": {"c~d": -Infinity}, "s": "NaN"})", "session.json");
  ASSERT_EQ(issues.size(), 3u);
  std::vector<std::string> fields;
  for (const Issue& i : issues) {
    EXPECT_EQ(i.file, "session.json");
    EXPECT_NE(i.message.find("NaN or Infinity"), std::string::npos);
    fields.push_back(i.field);
  }
  std::sort(fields.begin(), fields.end());
  EXPECT_EQ(fields, (std::vector<std::string>{"/a~1b/c~0d", "/views/0/t/1", "/views/1/t/0"}));
}

TEST(Json, NaNInsideStringsIsNotANumber) {
  const Json j = ParseJson(R"({"note": "NaN and Infinity are words here", "x": 1.5})", "ok.json");
  EXPECT_EQ(j["note"], "NaN and Infinity are words here");
  EXPECT_TRUE(FindNonFiniteNumbers(j).empty());
}

TEST(Json, FindNonFiniteNumbersInBuiltDocuments) {
  Json j;
  j["a"] = {1.0, std::numeric_limits<double>::quiet_NaN()};
  j["b"]["c"] = std::numeric_limits<double>::infinity();
  j["d"] = 3;
  EXPECT_EQ(FindNonFiniteNumbers(j), (std::vector<std::string>{"/a/1", "/b/c"}));
}

TEST(Json, ReadMissingFileNamesIt) {
  try {
    ReadJsonFile("/nonexistent/seereach/x.json");
    FAIL();
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    EXPECT_EQ(e.issues()[0].file, "/nonexistent/seereach/x.json");
  }
}

TEST(Json, DumpIsDeterministicSortedAndRoundTrips) {
  Json a;
  a["zeta"] = 0.1;
  a["alpha"] = {{"y", 2}, {"x", 1}};
  a["mid"] = 1.0 / 3.0;
  Json b;
  b["mid"] = 1.0 / 3.0;
  b["alpha"] = {{"x", 1}, {"y", 2}};
  b["zeta"] = 0.1;
  const std::string text = DumpJson(a);
  EXPECT_EQ(text, DumpJson(b));
  EXPECT_EQ(text.back(), '\n');
  EXPECT_LT(text.find("\"alpha\""), text.find("\"mid\""));
  EXPECT_LT(text.find("\"mid\""), text.find("\"zeta\""));
  EXPECT_NE(text.find("0.1\n"), std::string::npos) << text;  // shortest round-trip form
  const Json back = ParseJson(text, "t.json");
  EXPECT_EQ(back["mid"].get<double>(), 1.0 / 3.0);  // bit-exact
  EXPECT_EQ(back, a);
  EXPECT_EQ(DumpJson(Json{{"k", {1, 2}}}), "{\n  \"k\": [\n    1,\n    2\n  ]\n}\n");
}

TEST(Json, WriteJsonFileRoundTripsAndOrderedKeepsOrder) {
  const test_support::TempDir tmp("seereach-json");
  const fs::path dir = tmp.path();
  const Json j = {{"b", 1}, {"a", {true, nullptr, "s"}}};
  WriteJsonFile(dir / "x.json", j);
  EXPECT_EQ(ReadJsonFile(dir / "x.json"), j);
  EXPECT_EQ(ReadFileBytes(dir / "x.json"), DumpJson(j));
  OrderedJson o;
  o["z"] = 1;
  o["a"] = 2;
  WriteJsonFile(dir / "o.json", o);
  const std::string text = ReadFileBytes(dir / "o.json");
  EXPECT_LT(text.find("\"z\""), text.find("\"a\""));
}

TEST(Json, EmbeddedSchemasArePresent) {
  const auto names = EmbeddedSchemaNames();
  for (const char* name : {"session.schema.json", "annotations.schema.json"}) {
    EXPECT_NE(std::find(names.begin(), names.end(), name), names.end()) << name;
    const Json schema = Json::parse(EmbeddedSchemaText(name));
    EXPECT_EQ(schema["$id"], name);
  }
}

TEST(Json, SchemaViolationsCarryPointers) {
  const Json doc = Json::parse(R"({
    "images": [{"id": "one", "file_name": "a.png"}],
    "categories": [{"id": 1, "name": "bunch"}],
    "annotations": []})");
  const auto issues = ValidateJsonSchema(doc, "annotations.schema.json", "ann.json");
  ASSERT_EQ(issues.size(), 2u);
  std::vector<std::string> fields;
  for (const Issue& i : issues) {
    EXPECT_EQ(i.file, "ann.json");
    EXPECT_NE(i.message.find("annotations.schema.json"), std::string::npos);
    fields.push_back(i.field);
  }
  std::sort(fields.begin(), fields.end());
  EXPECT_EQ(fields, (std::vector<std::string>{"/categories/0", "/images/0/id"}));
  EXPECT_THROW(RequireJsonSchema(doc, "annotations.schema.json", "ann.json"), InputError);
  EXPECT_NO_THROW(RequireJsonSchema(Json::parse(R"({"images": [], "annotations": [],
      "categories": [{"id": 1, "name": "leaf", "keypoints": []}]})"),
                                    "annotations.schema.json", "ann.json"));
}

TEST(Json, EverySchemaProblemOfOneObjectIsReported) {
  // Two required keys missing from the same object: both are named.
  const Json doc = Json::parse(R"({"images": [], "annotations": [{"id": 1, "image_id": 1}],
      "categories": [{"id": 1, "name": "leaf", "keypoints": []}]})");
  const auto issues = ValidateJsonSchema(doc, "annotations.schema.json", "ann.json");
  ASSERT_EQ(issues.size(), 2u);
  std::string all;
  for (const Issue& i : issues) {
    EXPECT_EQ(i.field, "/annotations/0");
    all += i.message + "\n";
  }
  EXPECT_NE(all.find("category_id"), std::string::npos) << all;
  EXPECT_NE(all.find("keypoints"), std::string::npos) << all;
}

TEST(Json, UnknownKeyIsReportedAtTheKey) {
  Json doc = Json::parse(R"({"format": "seereach.session", "format_version": 1, "session_id": "s",
      "cameras": [{"id": 1, "model": "PINHOLE", "width": 4, "height": 4, "fx": 1, "fy": 1,
                   "cx": 2, "skew": 0}],
      "views": [{"id": 1, "image": "a.png", "camera_id": 1,
                 "world_from_cam": {"rotation_wxyz": [1, 0, 0, 0], "translation_m": [0, 0, 0]}}],
      "extra/key": true})");
  const auto issues = ValidateJsonSchema(doc, "session.schema.json", "session.json");
  std::vector<std::string> fields;
  for (const Issue& i : issues) fields.push_back(i.field);
  std::sort(fields.begin(), fields.end());
  // The missing cy of the same camera is reported too.
  EXPECT_EQ(fields, (std::vector<std::string>{"/cameras/0", "/cameras/0/skew", "/extra~1key"}));
}

}  // namespace
}  // namespace seereach
