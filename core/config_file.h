#pragma once
// Configuration files in YAML (PIPELINE.yaml, dataset, training and
// experiment configurations): read into JSON with each node's line, then
// checked against a schema with messages that name the key and the line.

#include <functional>
#include <map>
#include <string>
#include <vector>

#include "core/json.h"

namespace seereach {

// Parses a YAML document into JSON: plain scalars become null, booleans,
// integers or numbers when they read as such (YAML 1.2 core schema), quoted
// scalars stay strings. `lines` receives the source line of every node by
// JSON pointer. Throws UsageError with the line on syntax errors or
// duplicate keys.
Json YamlToJson(const std::string& text, const std::string& file_for_messages, std::map<std::string, int>* lines);
// A plain YAML scalar read the same way ("512" -> 512, "true" -> true).
Json ParseYamlScalar(const std::string& text);

// Every key under `json` that `schema` does not declare where it says
// additionalProperties: false, as JSON pointers.
std::vector<std::string> UnknownKeys(const Json& json, const Json& schema);

// Checks a configuration document against the embedded schema `schema_name`:
// unknown keys first, then the schema's own violations, every one on its
// own line prefixed by where(pointer) (the file and line, or the flag).
// Throws UsageError listing them all.
void CheckConfigAgainstSchema(const Json& document, const char* schema_name, const std::string& file,
                              const std::function<std::string(const std::string&)>& where);

}  // namespace seereach
