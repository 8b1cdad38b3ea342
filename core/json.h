#pragma once
// JSON reading with errors that name the file and position, writing through
// the atomic-write helper, and JSON Schema validation against the schemas
// compiled into the binary (schemas/*.schema.json).

#include <filesystem>
#include <string>
#include <string_view>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/error.h"

namespace seereach {

using Json = nlohmann::json;
// Keeps key order as written; used where output order is part of the format.
using OrderedJson = nlohmann::ordered_json;

// Parses a JSON file. Throws InputError (file, position, reason) on missing
// file, invalid UTF-8, truncation or syntax errors.
Json ReadJsonFile(const std::filesystem::path& path);
Json ParseJson(const std::string& text, const std::string& file_for_messages);

// Whether the bytes are well-formed UTF-8 (no overlong forms, surrogates or
// code points beyond U+10FFFF): what JSON strings must be.
bool IsValidUtf8(std::string_view bytes);

// Serialises deterministically (sorted keys, shortest round-trip doubles,
// 2-space indent, trailing newline) and writes atomically.
void WriteJsonFile(const std::filesystem::path& path, const Json& json);
void WriteJsonFile(const std::filesystem::path& path, const OrderedJson& json);
std::string DumpJson(const Json& json);

// Validates `json` against the embedded schema `schema_name`
// (e.g. "session.schema.json"). Returns one Issue per violation, each with
// `file` set to `file_for_messages` and `field` a JSON pointer.
std::vector<Issue> ValidateJsonSchema(const Json& json, const std::string& schema_name,
                                      const std::string& file_for_messages);

// Throws InputError with every violation if there is any.
void RequireJsonSchema(const Json& json, const std::string& schema_name, const std::string& file_for_messages);

// The names of all embedded schemas, and the text of one (throws if unknown).
std::vector<std::string> EmbeddedSchemaNames();
const std::string& EmbeddedSchemaText(const std::string& schema_name);

// Recursively finds numbers that are NaN or infinite (nlohmann can hold them
// after programmatic construction); returns their JSON pointers.
std::vector<std::string> FindNonFiniteNumbers(const Json& json);

}  // namespace seereach
