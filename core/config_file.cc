#include "core/config_file.h"

#include <regex>

#include <yaml-cpp/yaml.h>

#include "core/error.h"

namespace seereach {
namespace {

std::string Line(const std::string& file, int line) { return line > 0 ? file + ":" + std::to_string(line) : file; }

Json NodeToJson(const YAML::Node& node, const std::string& pointer, const std::string& file,
                std::map<std::string, int>* lines) {
  if (lines) (*lines)[pointer] = node.Mark().line + 1;
  switch (node.Type()) {
    case YAML::NodeType::Undefined:
    case YAML::NodeType::Null: return nullptr;
    case YAML::NodeType::Scalar:
      // Quoted scalars carry the non-specific tag "!": always strings.
      if (node.Tag() == "!") return node.Scalar();
      return ParseYamlScalar(node.Scalar());
    case YAML::NodeType::Sequence: {
      Json array = Json::array();
      for (size_t i = 0; i < node.size(); ++i) {
        array.push_back(NodeToJson(node[i], pointer + "/" + std::to_string(i), file, lines));
      }
      return array;
    }
    case YAML::NodeType::Map: {
      Json object = Json::object();
      for (const auto& kv : node) {
        if (!kv.first.IsScalar()) {
          throw UsageError(Line(file, kv.first.Mark().line + 1) + ": keys must be plain names");
        }
        const std::string key = kv.first.Scalar();
        const std::string child = pointer + "/" + JsonPointerToken(key);
        if (object.contains(key)) {
          throw UsageError(Line(file, kv.first.Mark().line + 1) + ": key '" + child + "' given twice");
        }
        object[key] = NodeToJson(kv.second, child, file, lines);
      }
      return object;
    }
  }
  return nullptr;
}

}  // namespace

Json ParseYamlScalar(const std::string& text) {
  static const std::regex integer("^[-+]?[0-9]+$");
  static const std::regex number("^[-+]?(\\.[0-9]+|[0-9]+(\\.[0-9]*)?)([eE][-+]?[0-9]+)?$");
  if (text.empty() || text == "~" || text == "null" || text == "Null" || text == "NULL") return nullptr;
  if (text == "true" || text == "True" || text == "TRUE") return true;
  if (text == "false" || text == "False" || text == "FALSE") return false;
  if (std::regex_match(text, integer)) {
    try {
      if (text[0] == '-') return std::stoll(text);
      return std::stoull(text[0] == '+' ? text.substr(1) : text);
    } catch (const std::out_of_range&) {
      return text;
    }
  }
  if (std::regex_match(text, number)) {
    // Beyond a double's range (1e999, 1e-999): kept as written, as an
    // integer beyond 64 bits is, so the schema names the key.
    try {
      return std::stod(text);
    } catch (const std::out_of_range&) {
      return text;
    }
  }
  return text;
}

Json YamlToJson(const std::string& text, const std::string& file, std::map<std::string, int>* lines) {
  // yaml-cpp passes any bytes through; configuration strings must be
  // UTF-8 (they become JSON, and the schema checks count characters).
  if (!IsValidUtf8(text)) {
    // A newline byte is never part of a multi-byte sequence: check by line.
    int line = 1;
    for (size_t start = 0; start <= text.size(); ++line) {
      const size_t end = std::min(text.find('\n', start), text.size());
      if (!IsValidUtf8(std::string_view(text).substr(start, end - start))) break;
      start = end + 1;
    }
    throw UsageError(Line(file, line) + ": not valid UTF-8 (save the file as UTF-8)");
  }
  YAML::Node root;
  try {
    root = YAML::Load(text);
  } catch (const YAML::Exception& e) {
    throw UsageError(Line(file, e.mark.line + 1) + ": not valid YAML: " + e.msg);
  }
  if (root.IsNull()) return Json::object();
  return NodeToJson(root, "", file, lines);
}

std::vector<std::string> UnknownKeys(const Json& json, const Json& schema) {
  std::vector<std::string> unknown;
  std::function<void(const Json&, const Json&, const std::string&)> walk = [&](const Json& value, const Json& s,
                                                                               const std::string& pointer) {
    if (value.is_object() && s.contains("properties")) {
      const Json& properties = s.at("properties");
      const bool closed = s.contains("additionalProperties") && s.at("additionalProperties") == false;
      for (const auto& [key, child] : value.items()) {
        const std::string p = pointer + "/" + JsonPointerToken(key);
        if (properties.contains(key)) walk(child, properties.at(key), p);
        else if (closed) unknown.push_back(p);
      }
    } else if (value.is_array() && s.contains("items") && s.at("items").is_object()) {
      for (size_t i = 0; i < value.size(); ++i) walk(value[i], s.at("items"), pointer + "/" + std::to_string(i));
    }
  };
  walk(json, schema, "");
  return unknown;
}

void CheckConfigAgainstSchema(const Json& document, const char* schema_name, const std::string& file,
                              const std::function<std::string(const std::string&)>& where) {
  const Json schema = Json::parse(EmbeddedSchemaText(schema_name));
  const std::vector<std::string> unknown = UnknownKeys(document, schema);
  if (!unknown.empty()) {
    std::string message;
    for (const std::string& p : unknown) {
      message += (message.empty() ? "" : "\n") + where(p) + ": unknown key '" + p + "'";
    }
    throw UsageError(message);
  }
  const std::vector<Issue> issues = ValidateJsonSchema(document, schema_name, file);
  if (!issues.empty()) {
    std::string message;
    for (const Issue& issue : issues) {
      message += (message.empty() ? "" : "\n") + where(issue.field) + ": key '" + issue.field + "': " + issue.message;
    }
    throw UsageError(message);
  }
}

}  // namespace seereach
