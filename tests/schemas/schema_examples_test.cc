// Every schema in schemas/ ships a valid example (schemas/examples/), the
// example validates, and the embedded copy in the binary is the file on disk.

#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "core/atomic_file.h"
#include "core/json.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

const fs::path kSchemaDir = fs::path(SEEREACH_SOURCE_DIR) / "schemas";

std::string ExampleFor(const std::string& schema_name) {
  const std::string stem = schema_name.substr(0, schema_name.size() - std::string(".schema.json").size());
  return (kSchemaDir / "examples" / (stem + ".example.json")).string();
}

TEST(SchemaExamples, EverySchemaHasAValidExample) {
  const auto names = EmbeddedSchemaNames();
  ASSERT_FALSE(names.empty());
  for (const std::string& name : names) {
    SCOPED_TRACE(name);
    const std::string example = ExampleFor(name);
    ASSERT_TRUE(fs::exists(example)) << "missing example " << example;
    const Json j = ReadJsonFile(example);
    const auto issues = ValidateJsonSchema(j, name, example);
    for (const auto& i : issues) ADD_FAILURE() << i.ToString();
  }
}

TEST(SchemaExamples, EmbeddedSchemasMatchTheFilesOnDisk) {
  for (const std::string& name : EmbeddedSchemaNames()) {
    EXPECT_EQ(EmbeddedSchemaText(name), ReadFileBytes(kSchemaDir / name)) << name;
  }
}

TEST(SchemaExamples, SchemasRejectAMutilatedExample) {
  // Guards against a schema that accepts anything: an object with none of
  // the required keys must fail every schema that has required keys.
  for (const std::string& name : EmbeddedSchemaNames()) {
    const Json schema = Json::parse(EmbeddedSchemaText(name));
    if (!schema.contains("required")) continue;
    EXPECT_FALSE(ValidateJsonSchema(Json::object(), name, "x").empty()) << name;
  }
}

}  // namespace
}  // namespace seereach
