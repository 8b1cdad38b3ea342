#include "core/json.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <memory>
#include <mutex>

#include <valijson/adapters/nlohmann_json_adapter.hpp>
#include <valijson/schema.hpp>
#include <valijson/schema_parser.hpp>
#include <valijson/validation_results.hpp>
#include <valijson/validator.hpp>

#include "core/atomic_file.h"

namespace seereach {
namespace internal {
const std::map<std::string, std::string>& EmbeddedSchemas();
}

namespace {

constexpr const char* kNonFiniteMarker = "__seereach_non_finite_number__";

// Python's json module and others write NaN / Infinity, which JSON forbids.
// Replace those bare tokens (outside strings) by a marker string so the
// error can name the field instead of a byte offset.
std::string MarkNonFiniteTokens(const std::string& text, bool* found) {
  std::string out;
  out.reserve(text.size());
  bool in_string = false;
  for (size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    if (in_string) {
      out += c;
      if (c == '\\' && i + 1 < text.size()) out += text[++i];
      else if (c == '"') in_string = false;
      continue;
    }
    if (c == '"') {
      in_string = true;
      out += c;
      continue;
    }
    for (const char* token : {"-Infinity", "Infinity", "NaN"}) {
      const size_t n = std::char_traits<char>::length(token);
      if (text.compare(i, n, token) == 0) {
        out += std::string("\"") + kNonFiniteMarker + "\"";
        i += n - 1;
        *found = true;
        goto next;
      }
    }
    out += c;
  next:;
  }
  return out;
}

void CollectMarkers(const Json& json, const std::string& pointer, std::vector<std::string>* out) {
  if (json.is_string() && json.get<std::string>() == kNonFiniteMarker) {
    out->push_back(pointer.empty() ? "/" : pointer);
  } else if (json.is_array()) {
    for (size_t i = 0; i < json.size(); ++i) CollectMarkers(json[i], pointer + "/" + std::to_string(i), out);
  } else if (json.is_object()) {
    for (auto it = json.begin(); it != json.end(); ++it) {
      CollectMarkers(it.value(), pointer + "/" + JsonPointerToken(it.key()), out);
    }
  }
}

}  // namespace

bool IsValidUtf8(std::string_view s) {
  size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    size_t n = 0;
    uint32_t cp = 0;
    if (c < 0x80) {
      ++i;
      continue;
    } else if ((c & 0xE0) == 0xC0) {
      n = 1;
      cp = c & 0x1F;
    } else if ((c & 0xF0) == 0xE0) {
      n = 2;
      cp = c & 0x0F;
    } else if ((c & 0xF8) == 0xF0) {
      n = 3;
      cp = c & 0x07;
    } else {
      return false;
    }
    if (i + n >= s.size()) return false;
    for (size_t k = 1; k <= n; ++k) {
      const auto cc = static_cast<unsigned char>(s[i + k]);
      if ((cc & 0xC0) != 0x80) return false;
      cp = (cp << 6) | (cc & 0x3F);
    }
    // Overlong forms, surrogates and code points beyond Unicode.
    if ((n == 1 && cp < 0x80) || (n == 2 && cp < 0x800) || (n == 3 && cp < 0x10000) || cp > 0x10FFFF ||
        (cp >= 0xD800 && cp <= 0xDFFF)) {
      return false;
    }
    i += n + 1;
  }
  return true;
}

namespace {

// nlohmann's message without its "[json.exception...] " prefix (the rest
// has line and column).
std::string NlohmannMessage(const Json::exception& e) {
  std::string what = e.what();
  const auto pos = what.find("] ");
  return pos == std::string::npos ? what : what.substr(pos + 2);
}

}  // namespace

Json ParseJson(const std::string& text, const std::string& file) {
  try {
    return Json::parse(text);
  } catch (const Json::out_of_range& e) {
    // A number beyond double's range (1e999): valid JSON, not representable.
    throw InputError(Issue{file, "", "", "invalid JSON: " + NlohmannMessage(e) + " (beyond the range of a double)"});
  } catch (const Json::parse_error& e) {
    bool found = false;
    const std::string marked = MarkNonFiniteTokens(text, &found);
    if (found) {
      Json lenient = Json::parse(marked, nullptr, /*allow_exceptions=*/false);
      if (!lenient.is_discarded()) {
        std::vector<std::string> pointers;
        CollectMarkers(lenient, "", &pointers);
        std::vector<Issue> issues;
        for (const std::string& p : pointers) {
          issues.push_back(Issue{file, "", p, "NaN or Infinity is not a valid JSON number (non-finite value)"});
        }
        throw InputError(std::move(issues));
      }
    }
    const std::string what = text.empty() ? "file is empty" : NlohmannMessage(e);
    throw InputError(Issue{file, "", "", "invalid JSON: " + what});
  }
}

Json ReadJsonFile(const std::filesystem::path& path) { return ParseJson(ReadFileBytes(path), path.string()); }

std::string DumpJson(const Json& json) { return json.dump(2, ' ', false, Json::error_handler_t::strict) + "\n"; }

// nlohmann writes NaN and infinity as null without a word; a stage that
// produced one has a bug, and the file would silently lose the value.
namespace {
template <typename J>
void CollectNonFinite(const J& json, const std::string& pointer, std::vector<std::string>* out);

// nlohmann writes NaN and infinity as null without a word: a stage that
// produced one has a bug, and the file would silently lose the value.
template <typename J>
void RequireFinite(const std::filesystem::path& path, const J& json) {
  std::vector<std::string> bad;
  CollectNonFinite(json, "", &bad);
  if (!bad.empty()) {
    throw std::runtime_error("refusing to write " + path.string() + ": non-finite number at " + bad.front());
  }
}
}  // namespace

void WriteJsonFile(const std::filesystem::path& path, const Json& json) {
  RequireFinite(path, json);
  AtomicWriteFile(path, DumpJson(json));
}

void WriteJsonFile(const std::filesystem::path& path, const OrderedJson& json) {
  RequireFinite(path, json);
  AtomicWriteFile(path, json.dump(2, ' ', false, OrderedJson::error_handler_t::strict) + "\n");
}

namespace {

class SchemaCache {
 public:
  const valijson::Schema& Get(const std::string& name) {
    std::lock_guard<std::mutex> lock(mutex_);
    auto it = schemas_.find(name);
    if (it != schemas_.end()) return *it->second;
    const Json doc = Json::parse(EmbeddedSchemaText(name));
    auto schema = std::make_unique<valijson::Schema>();
    valijson::SchemaParser parser;
    valijson::adapters::NlohmannJsonAdapter adapter(doc);
    // Schemas reference each other by file name ("camera.schema.json#/...").
    parser.populateSchema(
        adapter, *schema,
        [this](const std::string& uri) -> const Json* {
          const std::string file = uri.substr(uri.find_last_of('/') + 1);
          auto doc = std::make_unique<Json>(Json::parse(EmbeddedSchemaText(file)));
          const Json* raw = doc.get();
          fetched_.push_back(std::move(doc));
          return raw;
        },
        [](const Json*) {});
    auto& ref = *schema;
    schemas_.emplace(name, std::move(schema));
    return ref;
  }

 private:
  std::mutex mutex_;
  std::map<std::string, std::unique_ptr<valijson::Schema>> schemas_;
  std::vector<std::unique_ptr<Json>> fetched_;
};

SchemaCache& Cache() {
  static SchemaCache cache;
  return cache;
}

// valijson reports context as ["<root>", "[views]", "[0]", ...]; turn it into
// an RFC 6901 pointer.
std::string ContextToPointer(const std::vector<std::string>& context) {
  std::string out;
  for (const std::string& part : context) {
    if (part == "<root>") continue;
    std::string token = part;
    if (token.size() >= 2 && token.front() == '[' && token.back() == ']') {
      token = token.substr(1, token.size() - 2);
      if (token.size() >= 2 && token.front() == '"' && token.back() == '"') {
        token = token.substr(1, token.size() - 2);
      }
    }
    out += "/" + JsonPointerToken(token);
  }
  return out.empty() ? "/" : out;
}

// valijson reports an unknown key on its object; point at the key itself.
std::string UnknownKeyPointer(const std::string& pointer, const std::string& message) {
  static const std::string kUnknownKey =
      "could not be validated using 'properties' or 'additionalProperties' constraints: '";
  const size_t at = message.find(kUnknownKey);
  if (at == std::string::npos) return pointer;
  const size_t begin = at + kUnknownKey.size();
  const size_t end = message.find('\'', begin);
  if (end == std::string::npos) return pointer;
  return (pointer == "/" ? "" : pointer) + "/" + JsonPointerToken(message.substr(begin, end - begin));
}

template <typename J>
void CollectNonFinite(const J& json, const std::string& pointer, std::vector<std::string>* out) {
  if (json.is_number_float()) {
    if (!std::isfinite(json.template get<double>())) out->push_back(pointer.empty() ? "/" : pointer);
  } else if (json.is_array()) {
    for (size_t i = 0; i < json.size(); ++i) {
      CollectNonFinite(json[i], pointer + "/" + std::to_string(i), out);
    }
  } else if (json.is_object()) {
    for (auto it = json.begin(); it != json.end(); ++it) {
      CollectNonFinite(it.value(), pointer + "/" + JsonPointerToken(it.key()), out);
    }
  }
}

}  // namespace

std::vector<std::string> EmbeddedSchemaNames() {
  std::vector<std::string> names;
  for (const auto& [name, text] : internal::EmbeddedSchemas()) names.push_back(name);
  return names;
}

const std::string& EmbeddedSchemaText(const std::string& schema_name) {
  const auto& schemas = internal::EmbeddedSchemas();
  auto it = schemas.find(schema_name);
  SEEREACH_CHECK(it != schemas.end(), "unknown embedded schema " + schema_name);
  return it->second;
}

std::vector<Issue> ValidateJsonSchema(const Json& json, const std::string& schema_name, const std::string& file) {
  const valijson::Schema& schema = Cache().Get(schema_name);
  valijson::Validator validator(valijson::Validator::kStrongTypes);
  valijson::ValidationResults results;
  valijson::adapters::NlohmannJsonAdapter target(json);
  std::vector<Issue> issues;
  if (validator.validate(schema, target, &results)) return issues;
  // valijson reports a failing leaf and then every enclosing constraint that
  // failed because of it; keep the errors of the deepest pointers. One
  // pointer can fail several constraints (two missing required keys), so
  // every distinct message of a pointer is kept, in the order seen.
  valijson::ValidationResults::Error error;
  std::map<std::string, std::vector<std::string>> by_pointer;
  std::vector<std::string> order;
  while (results.popError(error)) {
    const std::string pointer = ContextToPointer(error.context);
    auto [it, inserted] = by_pointer.try_emplace(pointer);
    if (inserted) order.push_back(pointer);
    if (std::find(it->second.begin(), it->second.end(), error.description) == it->second.end()) {
      it->second.push_back(error.description);
    }
  }
  // True when another reported pointer lies below `pointer`.
  auto has_child = [&order](const std::string& pointer) {
    for (const std::string& other : order) {
      if (other.size() > pointer.size() && other.compare(0, pointer.size(), pointer) == 0 &&
          (pointer == "/" || other[pointer.size()] == '/')) {
        return true;
      }
    }
    return false;
  };
  for (const std::string& pointer : order) {
    // valijson's "Failed to validate ..." lines restate a more specific
    // message of the same pointer (if-then-else); keep them only when alone.
    const std::vector<std::string>& messages = by_pointer[pointer];
    const bool has_specific = std::any_of(messages.begin(), messages.end(),
                                          [](const std::string& m) { return m.rfind("Failed to validate", 0) != 0; });
    for (const std::string& message : messages) {
      // Skip a parent whose failure is explained by a more specific child.
      // An unknown key is its own, deeper field, unless errors below it
      // show that another branch (oneOf) knew the key.
      const std::string field = UnknownKeyPointer(pointer, message);
      if (has_child(field) || (field == pointer && has_child(pointer))) continue;
      if (has_specific && message.rfind("Failed to validate", 0) == 0) continue;
      issues.push_back(Issue{file, "", field, "schema " + schema_name + ": " + message});
    }
  }
  return issues;
}

void RequireJsonSchema(const Json& json, const std::string& schema_name, const std::string& file) {
  std::vector<Issue> issues = ValidateJsonSchema(json, schema_name, file);
  if (!issues.empty()) throw InputError(std::move(issues));
}

std::vector<std::string> FindNonFiniteNumbers(const Json& json) {
  std::vector<std::string> out;
  CollectNonFinite(json, "", &out);
  return out;
}

}  // namespace seereach
