// Cultivar configs: the shipped files load and differ as documented, the
// distributions draw inside their ranges, and every kind of bad file is an
// InputError that names the file and the JSON pointer of the bad field.

#include "sim/cultivar.h"

#include <cstdlib>
#include <filesystem>
#include <functional>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"
#include "core/rng.h"
#include "tests/support/temp_dir.h"

namespace seereach::sim {
namespace {

namespace fs = std::filesystem;

const fs::path kDataDir = fs::path(SEEREACH_SOURCE_DIR) / "data";

// A shipped cultivar as JSON with its mesh paths made absolute, so a copy
// written anywhere still finds the meshes.
Json ShippedJson(const std::string& name) {
  Json json = ReadJsonFile(kDataDir / "cultivars" / (name + ".json"));
  for (auto& [key, value] : json["meshes"].items()) {
    value = (kDataDir / "cultivars" / value.get<std::string>()).lexically_normal().string();
  }
  return json;
}

// Writes `json` and expects loading it to fail with an issue at `field`
// naming the written file.
void ExpectBadField(const Json& json, const std::string& test_name, const std::string& field) {
  const test_support::TempDir tmp_dir("seereach-cultivar-" + test_name);
  const fs::path file = tmp_dir.path() / "bad.json";
  WriteJsonFile(file, json);
  try {
    LoadCultivarFile(file);
    FAIL() << "no InputError for " << field;
  } catch (const InputError& e) {
    bool found = false;
    for (const Issue& issue : e.issues()) {
      EXPECT_EQ(issue.file, file.string());
      if (issue.field == field) found = true;
    }
    EXPECT_TRUE(found) << "expected an issue at " << field << ", got: " << e.what();
  }
}

TEST(CultivarTest, ShippedCultivarsLoadByNameAndByPath) {
  const std::vector<std::string> names = ListCultivars(kDataDir);
  ASSERT_EQ(names, (std::vector<std::string>{"large_leaf_dense", "medium_leaf", "small_leaf_sparse"}));
  int held_out = 0;
  for (const std::string& name : names) {
    const Cultivar by_name = LoadCultivar(name, kDataDir);
    EXPECT_EQ(by_name.name, name);
    const Cultivar by_path = LoadCultivar((kDataDir / "cultivars" / (name + ".json")).string(), kDataDir);
    EXPECT_EQ(by_path.name, name);
    EXPECT_EQ(by_path.leaves.radius_m.max, by_name.leaves.radius_m.max);
    EXPECT_TRUE(fs::is_regular_file(by_name.meshes.leaf)) << by_name.meshes.leaf;
    if (by_name.held_out) ++held_out;
  }
  EXPECT_EQ(held_out, 1);
  EXPECT_TRUE(LoadCultivar("large_leaf_dense", kDataDir).held_out);
}

TEST(CultivarTest, ShippedCultivarsDifferInLeafSizeAndDensity) {
  const Cultivar small = LoadCultivar("small_leaf_sparse", kDataDir);
  const Cultivar medium = LoadCultivar("medium_leaf", kDataDir);
  const Cultivar large = LoadCultivar("large_leaf_dense", kDataDir);
  EXPECT_LT(*small.leaves.radius_m.mean, *medium.leaves.radius_m.mean);
  EXPECT_LT(*medium.leaves.radius_m.mean, *large.leaves.radius_m.mean);
  EXPECT_LT(small.canopy.leaves_per_m, medium.canopy.leaves_per_m);
  EXPECT_LT(medium.canopy.leaves_per_m, large.canopy.leaves_per_m);
  EXPECT_LE(small.leaves.per_bunch.max, medium.leaves.per_bunch.min);
  EXPECT_LE(medium.leaves.per_bunch.max, large.leaves.per_bunch.min);
}

// Every shipped cultivar can produce all three regimes of docs/design.md §2:
// offsets below the smallest leaf radius (near-axis), between, and beyond
// the largest r_B + r_L (distant).
TEST(CultivarTest, ShippedOffsetRangesCoverAllRegimes) {
  for (const std::string& name : ListCultivars(kDataDir)) {
    const Cultivar c = LoadCultivar(name, kDataDir);
    EXPECT_LT(c.leaves.offset_m.min, c.leaves.radius_m.min) << name;
    EXPECT_GT(c.leaves.offset_m.max, c.bunch.radius_m.max + c.leaves.radius_m.max) << name;
    EXPECT_GT(c.leaves.distance_m.min, 0.0) << name;
  }
}

// The schema's example is a shipped cultivar verbatim, so it passes the
// content checks too (its mesh paths are relative to data/cultivars/).
TEST(CultivarTest, SchemaExampleIsAShippedCultivar) {
  const fs::path example = fs::path(SEEREACH_SOURCE_DIR) / "schemas" / "examples" / "cultivar.example.json";
  const Json json = ReadJsonFile(example);
  const std::string name = json.at("name").get<std::string>();
  const fs::path shipped = kDataDir / "cultivars" / (name + ".json");
  EXPECT_EQ(ReadFileBytes(example), ReadFileBytes(shipped));
  EXPECT_EQ(CultivarFromJson(json, shipped).name, name);
}

TEST(CultivarTest, UnknownNameListsAvailableCultivars) {
  try {
    LoadCultivar("no_such_cultivar", kDataDir);
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    ASSERT_EQ(e.issues().size(), 1u);
    const std::string message = e.issues()[0].message;
    EXPECT_NE(message.find("no_such_cultivar"), std::string::npos);
    for (const char* name : {"large_leaf_dense", "medium_leaf", "small_leaf_sparse"}) {
      EXPECT_NE(message.find(name), std::string::npos) << message;
    }
    EXPECT_EQ(e.issues()[0].file, (kDataDir / "cultivars" / "no_such_cultivar.json").string());
  }
}

TEST(CultivarTest, DataDirFromEnvironment) {
  const test_support::TempDir tmp_dir("seereach-cultivar-env");
  const fs::path dir = tmp_dir.path();
  Json json = ShippedJson("medium_leaf");
  json["name"] = "env_only";
  WriteJsonFile(dir / "cultivars" / "env_only.json", json);
  ASSERT_EQ(setenv("SEEREACH_DATA_DIR", dir.c_str(), 1), 0);
  EXPECT_EQ(DefaultDataDir(), dir);
  EXPECT_EQ(LoadCultivar("env_only").name, "env_only");
  unsetenv("SEEREACH_DATA_DIR");
  EXPECT_EQ(DefaultDataDir(), kDataDir);
}

TEST(CultivarTest, NameMustMatchFileName) {
  const test_support::TempDir tmp_dir("seereach-cultivar-rename");
  const fs::path dir = tmp_dir.path();
  WriteJsonFile(dir / "cultivars" / "other.json", ShippedJson("medium_leaf"));
  try {
    LoadCultivar("other", dir);
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues()[0].field, "/name");
  }
}

TEST(CultivarTest, WrongTypeIsSchemaError) {
  Json json = ShippedJson("medium_leaf");
  json["bunch"]["radius_m"]["min"] = "big";
  ExpectBadField(json, "wrong_type", "/bunch/radius_m/min");
  json = ShippedJson("medium_leaf");
  json["leaves"]["per_bunch"]["max"] = 2.5;
  ExpectBadField(json, "non_integer_count", "/leaves/per_bunch/max");
  json = ShippedJson("medium_leaf");
  json["held_out"] = "no";
  ExpectBadField(json, "held_out_type", "/held_out");
}

TEST(CultivarTest, NonPositiveRadiusIsRejected) {
  Json json = ShippedJson("medium_leaf");
  json["leaves"]["radius_m"]["min"] = -0.01;
  ExpectBadField(json, "negative_leaf_radius", "/leaves/radius_m/min");
  json = ShippedJson("medium_leaf");
  json["bunch"]["cut_zone_radius_m"] = 0.0;
  ExpectBadField(json, "zero_cut_zone", "/bunch/cut_zone_radius_m");
  json = ShippedJson("medium_leaf");
  json["trellis"]["post_radius_m"] = -1.0;
  ExpectBadField(json, "negative_post", "/trellis/post_radius_m");
}

TEST(CultivarTest, MinAboveMaxIsRejected) {
  Json json = ShippedJson("medium_leaf");
  json["leaves"]["distance_m"]["min"] = 0.5;
  json["leaves"]["distance_m"]["max"] = 0.2;
  ExpectBadField(json, "min_above_max", "/leaves/distance_m");
  json = ShippedJson("medium_leaf");
  json["bunch"]["berry_count"] = {{"min", 90}, {"max", 50}};
  ExpectBadField(json, "count_min_above_max", "/bunch/berry_count");
}

TEST(CultivarTest, OtherContentErrors) {
  Json json = ShippedJson("medium_leaf");
  json["leaves"]["per_bunch"]["min"] = 0;
  ExpectBadField(json, "zero_count", "/leaves/per_bunch/min");
  json = ShippedJson("medium_leaf");
  json["bunch"]["radius_m"]["mean"] = 0.2;
  ExpectBadField(json, "mean_outside", "/bunch/radius_m/mean");
  json = ShippedJson("medium_leaf");
  json["leaves"]["offset_m"]["min"] = -0.05;
  ExpectBadField(json, "negative_offset", "/leaves/offset_m/min");
  json = ShippedJson("medium_leaf");
  json["bunch"]["berry_radius_m"] = {{"min", 0.01}, {"max", 0.05}};
  ExpectBadField(json, "berry_too_big", "/bunch/berry_radius_m/max");
  json = ShippedJson("medium_leaf");
  json["leaves"]["albedo"] = {0.1, 1.5, 0.1};
  ExpectBadField(json, "colour", "/leaves/albedo/1");
  json = ShippedJson("medium_leaf");
  json["bunch"]["radius_m"].erase("sd");
  ExpectBadField(json, "mean_without_sd", "/bunch/radius_m");
}

TEST(CultivarTest, MissingMeshIsRejected) {
  Json json = ShippedJson("medium_leaf");
  json["meshes"]["leaf"] = "no_such_leaf.obj";
  ExpectBadField(json, "missing_mesh", "/meshes/leaf");
}

TEST(CultivarTest, EveryIssueIsReported) {
  Json json = ShippedJson("medium_leaf");
  json["leaves"]["radius_m"]["min"] = -0.01;
  json["trellis"]["row_length_m"] = 0.0;
  const test_support::TempDir tmp_dir("seereach-cultivar-two_issues");
  const fs::path file = tmp_dir.path() / "bad.json";
  WriteJsonFile(file, json);
  try {
    LoadCultivarFile(file);
    FAIL() << "no InputError";
  } catch (const InputError& e) {
    EXPECT_EQ(e.issues().size(), 2u) << e.what();
  }
}

TEST(CultivarTest, RealDistributionStaysInRangeWithExpectedMean) {
  Rng rng(7);
  const RealDistribution uniform{0.2, 0.6, std::nullopt, std::nullopt};
  const RealDistribution normal{0.0, 1.0, 0.5, 0.1};
  double sum_uniform = 0.0, sum_normal = 0.0, sum_sq_normal = 0.0;
  const int n = 20000;
  for (int i = 0; i < n; ++i) {
    const double u = uniform.Sample(&rng);
    const double v = normal.Sample(&rng);
    ASSERT_GE(u, 0.2);
    ASSERT_LE(u, 0.6);
    ASSERT_GE(v, 0.0);
    ASSERT_LE(v, 1.0);
    sum_uniform += u;
    sum_normal += v;
    sum_sq_normal += v * v;
  }
  // Means to within ~5 standard errors.
  EXPECT_NEAR(sum_uniform / n, 0.4, 5 * 0.1155 / std::sqrt(n));
  EXPECT_NEAR(sum_normal / n, 0.5, 5 * 0.1 / std::sqrt(n));
  const double var = sum_sq_normal / n - (sum_normal / n) * (sum_normal / n);
  EXPECT_NEAR(std::sqrt(var), 0.1, 0.005);
}

TEST(CultivarTest, IntDistributionCoversBothEnds) {
  Rng rng(3);
  const IntDistribution d{2, 4};
  int counts[5] = {0, 0, 0, 0, 0};
  for (int i = 0; i < 3000; ++i) {
    const int v = d.Sample(&rng);
    ASSERT_GE(v, 2);
    ASSERT_LE(v, 4);
    ++counts[v];
  }
  for (int v = 2; v <= 4; ++v) EXPECT_NEAR(counts[v], 1000, 150) << v;
}

}  // namespace
}  // namespace seereach::sim
