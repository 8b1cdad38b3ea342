#include "io/ros2_bag.h"

#include <algorithm>
#include <bit>
#include <cstring>
#include <map>
#include <memory>
#include <tuple>

#include <sqlite3.h>
#include <yaml-cpp/yaml.h>

#include "core/atomic_file.h"
#include "core/error.h"
#include "core/json.h"

namespace fs = std::filesystem;

namespace seereach {

CdrError::CdrError(std::string field, size_t offset, const std::string& what)
    : std::runtime_error(what), field_(std::move(field)), offset_(offset) {}

CdrReader::CdrReader(std::span<const uint8_t> data) : data_(data) {
  if (data_.size() < 4) {
    throw CdrError("(encapsulation header)", 0,
                   "truncated: a CDR message starts with a 4-byte header, the message has " +
                       std::to_string(data_.size()) + " bytes");
  }
  if (data_[0] != 0x00 || (data_[1] != 0x00 && data_[1] != 0x01)) {
    char hex[16];
    std::snprintf(hex, sizeof(hex), "%02x %02x", data_[0], data_[1]);
    throw CdrError("(encapsulation header)", 0,
                   std::string("representation ") + hex +
                       " is not plain CDR (00 01 little endian or 00 00 big endian): not a CDR message, or "
                       "XCDR2 / a compressed bag");
  }
  little_endian_ = data_[1] == 0x01;
  pos_ = 4;
}

void CdrReader::Align(size_t n, const std::string& field) {
  // Alignment counts from the byte after the encapsulation header.
  const size_t rel = pos_ - 4;
  const size_t pad = (n - rel % n) % n;
  if (pad > remaining()) {
    throw CdrError(field, pos_,
                   "truncated: the message ends at byte " + std::to_string(data_.size()) +
                       " inside the padding before this field");
  }
  pos_ += pad;
}

const uint8_t* CdrReader::Take(size_t n, const std::string& field) {
  if (n > remaining()) {
    throw CdrError(field, pos_,
                   "truncated: needs " + std::to_string(n) + " bytes at byte " + std::to_string(pos_) +
                       ", the message has " + std::to_string(remaining()) + " left");
  }
  const uint8_t* p = data_.data() + pos_;
  pos_ += n;
  return p;
}

template <typename T>
T CdrReader::Primitive(const std::string& field) {
  Align(sizeof(T), field);
  const uint8_t* p = Take(sizeof(T), field);
  std::array<uint8_t, sizeof(T)> bytes;
  std::memcpy(bytes.data(), p, sizeof(T));
  if (little_endian_ != (std::endian::native == std::endian::little)) std::reverse(bytes.begin(), bytes.end());
  T value;
  std::memcpy(&value, bytes.data(), sizeof(T));
  return value;
}

uint8_t CdrReader::U8(const std::string& field) { return *Take(1, field); }

bool CdrReader::Bool(const std::string& field) {
  const size_t at = pos_;
  const uint8_t v = U8(field);
  if (v > 1) throw CdrError(field, at, "a bool must be 0 or 1, found " + std::to_string(v));
  return v == 1;
}

uint32_t CdrReader::U32(const std::string& field) { return Primitive<uint32_t>(field); }
int32_t CdrReader::I32(const std::string& field) { return Primitive<int32_t>(field); }
double CdrReader::F64(const std::string& field) { return Primitive<double>(field); }

std::string CdrReader::String(const std::string& field) {
  const uint32_t length = U32(field + " (length)");
  const size_t at = pos_;
  if (length == 0) throw CdrError(field, at - 4, "string length 0: a CDR string counts its terminating NUL");
  if (length > remaining()) {
    throw CdrError(field, at,
                   "truncated: string length " + std::to_string(length) + " but the message has " +
                       std::to_string(remaining()) + " bytes left");
  }
  const uint8_t* p = Take(length, field);
  if (p[length - 1] != 0) throw CdrError(field, at + length - 1, "string is not NUL-terminated");
  const std::string s(reinterpret_cast<const char*>(p), length - 1);
  if (s.find('\0') != std::string::npos) throw CdrError(field, at, "string holds a NUL before its end");
  if (!IsValidUtf8(s)) throw CdrError(field, at, "string is not valid UTF-8");
  return s;
}

uint32_t CdrReader::SequenceCount(const std::string& field, size_t min_element_bytes) {
  const uint32_t count = U32(field + " (count)");
  if (min_element_bytes > 0 && count > remaining() / min_element_bytes) {
    throw CdrError(field, pos_ - 4,
                   "truncated: sequence of " + std::to_string(count) + " elements needs at least " +
                       std::to_string(static_cast<uint64_t>(count) * min_element_bytes) + " bytes, the message has " +
                       std::to_string(remaining()) + " left");
  }
  return count;
}

std::vector<double> CdrReader::F64Sequence(const std::string& field) {
  const uint32_t count = SequenceCount(field, 8);
  std::vector<double> out;
  out.reserve(count);
  for (uint32_t i = 0; i < count; ++i) out.push_back(F64(field + "[" + std::to_string(i) + "]"));
  return out;
}

std::span<const uint8_t> CdrReader::U8Sequence(const std::string& field) {
  const uint32_t count = SequenceCount(field, 1);
  return {Take(count, field), count};
}

// ------------------------------------------------------------------ messages

namespace {

RosTime ReadTime(CdrReader& r, const std::string& prefix) {
  RosTime t;
  t.sec = r.I32(prefix + ".sec");
  // Not checked against 10^9: rclpy writes Time(sec=0, nanosec=10^9) as
  // given (the real images bag of the tests holds one), and
  // Nanoseconds() adds it up correctly.
  t.nanosec = r.U32(prefix + ".nanosec");
  return t;
}

RosHeader ReadHeader(CdrReader& r, const std::string& prefix) {
  RosHeader h;
  h.stamp = ReadTime(r, prefix + ".stamp");
  h.frame_id = r.String(prefix + ".frame_id");
  return h;
}

template <size_t N>
std::array<double, N> ReadF64Array(CdrReader& r, const std::string& field) {
  std::array<double, N> out{};
  for (size_t i = 0; i < N; ++i) out[i] = r.F64(field + "[" + std::to_string(i) + "]");
  return out;
}

}  // namespace

RosImage DecodeRosImage(std::span<const uint8_t> data) {
  CdrReader r(data);
  RosImage m;
  m.header = ReadHeader(r, "header");
  m.height = r.U32("height");
  m.width = r.U32("width");
  m.encoding = r.String("encoding");
  m.is_bigendian = r.U8("is_bigendian");
  m.step = r.U32("step");
  m.data = r.U8Sequence("data");
  return m;
}

RosCameraInfo DecodeRosCameraInfo(std::span<const uint8_t> data) {
  CdrReader r(data);
  RosCameraInfo m;
  m.header = ReadHeader(r, "header");
  m.height = r.U32("height");
  m.width = r.U32("width");
  m.distortion_model = r.String("distortion_model");
  m.d = r.F64Sequence("d");
  m.k = ReadF64Array<9>(r, "k");
  m.r = ReadF64Array<9>(r, "r");
  m.p = ReadF64Array<12>(r, "p");
  m.binning_x = r.U32("binning_x");
  m.binning_y = r.U32("binning_y");
  m.roi_x_offset = r.U32("roi.x_offset");
  m.roi_y_offset = r.U32("roi.y_offset");
  m.roi_height = r.U32("roi.height");
  m.roi_width = r.U32("roi.width");
  m.roi_do_rectify = r.Bool("roi.do_rectify");
  return m;
}

std::vector<RosTransformStamped> DecodeRosTfMessage(std::span<const uint8_t> data) {
  CdrReader r(data);
  // Smallest TransformStamped: stamp 8, two one-character strings 2 x 5,
  // seven doubles 56 (alignment padding only adds).
  const uint32_t count = r.SequenceCount("transforms", 8 + 10 + 56);
  std::vector<RosTransformStamped> out;
  out.reserve(count);
  for (uint32_t i = 0; i < count; ++i) {
    const std::string p = "transforms[" + std::to_string(i) + "]";
    RosTransformStamped t;
    t.header = ReadHeader(r, p + ".header");
    t.child_frame_id = r.String(p + ".child_frame_id");
    t.translation.x() = r.F64(p + ".transform.translation.x");
    t.translation.y() = r.F64(p + ".transform.translation.y");
    t.translation.z() = r.F64(p + ".transform.translation.z");
    const double x = r.F64(p + ".transform.rotation.x");
    const double y = r.F64(p + ".transform.rotation.y");
    const double z = r.F64(p + ".transform.rotation.z");
    const double w = r.F64(p + ".transform.rotation.w");
    t.rotation = Eigen::Quaterniond(w, x, y, z);
    out.push_back(std::move(t));
  }
  return out;
}

// ------------------------------------------------------------------ metadata

namespace {

std::string YamlString(const YAML::Node& node, const std::string& key, const std::string& file,
                       const std::string& where, bool required) {
  const YAML::Node v = node[key];
  if (!v) {
    if (required) throw InputError(Issue{file, "", where + "/" + key, "missing"});
    return "";
  }
  if (!v.IsScalar()) throw InputError(Issue{file, "", where + "/" + key, "must be a string"});
  return v.as<std::string>();
}

int64_t YamlInt(const YAML::Node& node, const std::string& key, const std::string& file, const std::string& where) {
  const YAML::Node v = node[key];
  if (!v || !v.IsScalar()) throw InputError(Issue{file, "", where + "/" + key, "missing, or not an integer"});
  try {
    return v.as<int64_t>();
  } catch (const YAML::Exception&) {
    throw InputError(Issue{file, "", where + "/" + key, "'" + v.Scalar() + "' is not an integer"});
  }
}

}  // namespace

Ros2Metadata ParseRos2Metadata(const std::string& yaml_text, const std::string& file) {
  YAML::Node root;
  try {
    root = YAML::Load(yaml_text);
  } catch (const YAML::Exception& e) {
    throw InputError(Issue{file, "line " + std::to_string(e.mark.line + 1), "", "not valid YAML: " + e.msg});
  }
  const std::string top = "rosbag2_bagfile_information";
  if (!root.IsMap() || !root[top] || !root[top].IsMap()) {
    throw InputError(Issue{file, "", top, "missing: not a rosbag2 metadata.yaml"});
  }
  const YAML::Node info = root[top];
  Ros2Metadata m;
  const int64_t version = YamlInt(info, "version", file, top);
  if (version < 1 || version > 100) {
    throw InputError(
        Issue{file, "", top + "/version", "version " + std::to_string(version) + " is not a rosbag2 version"});
  }
  m.version = static_cast<int>(version);
  m.storage_identifier = YamlString(info, "storage_identifier", file, top, true);
  m.compression_format = YamlString(info, "compression_format", file, top, false);
  const YAML::Node paths = info["relative_file_paths"];
  if (!paths || !paths.IsSequence() || paths.size() == 0) {
    throw InputError(Issue{file, "", top + "/relative_file_paths", "missing or empty: the bag lists no storage files"});
  }
  for (size_t i = 0; i < paths.size(); ++i) {
    if (!paths[i].IsScalar() || paths[i].Scalar().empty()) {
      throw InputError(Issue{file, "", top + "/relative_file_paths/" + std::to_string(i), "must be a file name"});
    }
    m.relative_file_paths.push_back(paths[i].Scalar());
  }
  const YAML::Node topics = info["topics_with_message_count"];
  if (topics && !topics.IsSequence()) {
    throw InputError(Issue{file, "", top + "/topics_with_message_count", "must be a list"});
  }
  if (topics) {
    for (size_t i = 0; i < topics.size(); ++i) {
      const std::string where = top + "/topics_with_message_count/" + std::to_string(i);
      if (!topics[i].IsMap() || !topics[i]["topic_metadata"] || !topics[i]["topic_metadata"].IsMap()) {
        throw InputError(Issue{file, "", where + "/topic_metadata", "missing"});
      }
      const YAML::Node meta = topics[i]["topic_metadata"];
      Ros2Topic t;
      t.name = YamlString(meta, "name", file, where + "/topic_metadata", true);
      t.type = YamlString(meta, "type", file, where + "/topic_metadata", true);
      t.serialization_format = YamlString(meta, "serialization_format", file, where + "/topic_metadata", true);
      t.message_count = YamlInt(topics[i], "message_count", file, where);
      m.topics.push_back(std::move(t));
    }
  }
  return m;
}

// ------------------------------------------------------------------ SQLite

namespace {

// A .db3 opened read-only and immutable: SQLite neither takes locks nor
// looks for (or creates) -wal and -shm files, so read-only fixtures and
// bags copied without their WAL files open as they are.
class BagDatabase {
 public:
  explicit BagDatabase(const fs::path& file) : file_(file.string()) {
    const std::string uri = "file:" + Escape(fs::absolute(file).string()) + "?immutable=1";
    if (sqlite3_open_v2(uri.c_str(), &db_, SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr) != SQLITE_OK) {
      const std::string message = db_ != nullptr ? sqlite3_errmsg(db_) : "out of memory";
      sqlite3_close(db_);
      db_ = nullptr;
      throw InputError(Issue{file_, "", "", "cannot open as SQLite: " + message});
    }
  }
  ~BagDatabase() { sqlite3_close(db_); }
  BagDatabase(const BagDatabase&) = delete;
  BagDatabase& operator=(const BagDatabase&) = delete;

  sqlite3_stmt* Prepare(const std::string& sql) const {
    sqlite3_stmt* stmt = nullptr;
    if (sqlite3_prepare_v2(db_, sql.c_str(), -1, &stmt, nullptr) != SQLITE_OK) {
      const std::string message = sqlite3_errmsg(db_);
      throw InputError(Issue{file_, "", "", Explain(message)});
    }
    return stmt;
  }
  [[noreturn]] void Fail(const std::string& what) const {
    throw InputError(Issue{file_, "", "", what + ": " + Explain(sqlite3_errmsg(db_))});
  }
  const std::string& file() const { return file_; }

 private:
  // Percent-escape the characters a URI path cannot hold as they are.
  static std::string Escape(const std::string& path) {
    std::string out;
    for (const char c : path) {
      if (c == '%' || c == '?' || c == '#') {
        char buf[4];
        std::snprintf(buf, sizeof(buf), "%%%02X", static_cast<unsigned char>(c));
        out += buf;
      } else {
        out += c;
      }
    }
    return out;
  }
  static std::string Explain(const std::string& message) {
    if (message.find("file is not a database") != std::string::npos) {
      return "not a SQLite database (SQLite: " + message + "); rosbag2's sqlite3 storage writes .db3 files";
    }
    if (message.find("no such table") != std::string::npos) {
      return "not a rosbag2 database (SQLite: " + message + ")";
    }
    return "SQLite: " + message;
  }

  std::string file_;
  sqlite3* db_ = nullptr;
};

struct Statement {
  explicit Statement(sqlite3_stmt* s) : stmt(s) {}
  ~Statement() { sqlite3_finalize(stmt); }
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  sqlite3_stmt* stmt;
};

std::string ColumnText(sqlite3_stmt* stmt, int column) {
  const unsigned char* text = sqlite3_column_text(stmt, column);
  return text != nullptr ? reinterpret_cast<const char*>(text) : "";
}

struct DbTopic {
  int64_t id = 0;
  Ros2Topic topic;
};

std::vector<DbTopic> ReadTopics(const BagDatabase& db) {
  std::vector<DbTopic> topics;
  Statement s(db.Prepare(
      "SELECT t.id, t.name, t.type, t.serialization_format, (SELECT COUNT(*) FROM messages m WHERE m.topic_id = t.id) "
      "FROM topics t ORDER BY t.id"));
  int rc;
  while ((rc = sqlite3_step(s.stmt)) == SQLITE_ROW) {
    DbTopic t;
    t.id = sqlite3_column_int64(s.stmt, 0);
    t.topic.name = ColumnText(s.stmt, 1);
    t.topic.type = ColumnText(s.stmt, 2);
    t.topic.serialization_format = ColumnText(s.stmt, 3);
    t.topic.message_count = sqlite3_column_int64(s.stmt, 4);
    topics.push_back(std::move(t));
  }
  if (rc != SQLITE_DONE) db.Fail("reading the topics table");
  return topics;
}

}  // namespace

const Ros2Topic* Ros2Bag::FindTopic(const std::string& name) const {
  for (const Ros2Topic& t : topics) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

Ros2Bag OpenRos2Bag(const fs::path& dir) {
  if (!fs::is_directory(dir)) {
    throw InputError(Issue{
        dir.string(), "", "",
        fs::exists(dir) ? "not a directory: a ROS 2 bag is the directory that holds metadata.yaml" : "does not exist"});
  }
  const fs::path metadata_file = dir / kRos2MetadataFile;
  if (!fs::is_regular_file(metadata_file)) {
    throw InputError(Issue{metadata_file.string(), "", "",
                           "missing: a rosbag2 bag directory holds metadata.yaml (`ros2 bag reindex` rebuilds it)"});
  }
  Ros2Bag bag;
  bag.dir = dir;
  bag.metadata = ParseRos2Metadata(ReadFileBytes(metadata_file), metadata_file.string());
  const std::string top = "rosbag2_bagfile_information";
  if (bag.metadata.storage_identifier != "sqlite3") {
    throw InputError(Issue{metadata_file.string(), "", top + "/storage_identifier",
                           "storage '" + bag.metadata.storage_identifier +
                               "' is not read; only rosbag2's sqlite3 storage is (convert with `ros2 bag convert` "
                               "to storage_id sqlite3)"});
  }
  if (!bag.metadata.compression_format.empty()) {
    throw InputError(Issue{
        metadata_file.string(), "", top + "/compression_format",
        "compressed bags (" + bag.metadata.compression_format + ") are not read; decompress with `ros2 bag convert`"});
  }
  std::map<std::string, Ros2Topic> by_name;
  std::vector<Issue> issues;
  for (const std::string& rel : bag.metadata.relative_file_paths) {
    fs::path file = dir / rel;
    // rosbag2 before Foxy wrote the file name without its .db3 extension.
    if (!fs::exists(file) && fs::is_regular_file(dir / (rel + ".db3"))) file = dir / (rel + ".db3");
    if (fs::path(rel).is_absolute() || rel.find("..") != std::string::npos) {
      issues.push_back(Issue{metadata_file.string(), "", top + "/relative_file_paths",
                             "'" + rel + "' must be a path inside the bag directory"});
      continue;
    }
    if (!fs::is_regular_file(file)) {
      issues.push_back(
          Issue{metadata_file.string(), "", top + "/relative_file_paths", "'" + rel + "' is not in " + dir.string()});
      continue;
    }
    bag.db_files.push_back(file);
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  for (const fs::path& file : bag.db_files) {
    const BagDatabase db(file);
    for (DbTopic& t : ReadTopics(db)) {
      auto it = by_name.find(t.topic.name);
      if (it == by_name.end()) {
        by_name.emplace(t.topic.name, t.topic);
      } else if (it->second.type != t.topic.type) {
        issues.push_back(Issue{file.string(), "topic " + t.topic.name, "",
                               "type " + t.topic.type + " differs from " + it->second.type + " in an earlier file"});
      } else {
        it->second.message_count += t.topic.message_count;
      }
    }
  }
  for (const Ros2Topic& meta : bag.metadata.topics) {
    auto it = by_name.find(meta.name);
    if (it != by_name.end() && it->second.type != meta.type) {
      issues.push_back(Issue{metadata_file.string(), "topic " + meta.name, "",
                             "type " + meta.type + " but the database says " + it->second.type});
    }
  }
  for (auto& [name, topic] : by_name) {
    if (!IsValidUtf8(name) || !IsValidUtf8(topic.type)) {
      issues.push_back(Issue{bag.db_files.front().string(), "", "", "a topic name or type is not valid UTF-8"});
      continue;
    }
    if (topic.serialization_format != "cdr") {
      issues.push_back(Issue{bag.db_files.front().string(), "topic " + name, "",
                             "serialization format '" + topic.serialization_format + "' is not read (only cdr)"});
    }
    bag.topics.push_back(topic);
  }
  if (!issues.empty()) throw InputError(std::move(issues));
  return bag;
}

void ForEachRos2Message(const Ros2Bag& bag, const std::string& topic,
                        const std::function<void(const Ros2Message&)>& fn) {
  if (bag.FindTopic(topic) == nullptr) {
    std::string names;
    for (const Ros2Topic& t : bag.topics) names += (names.empty() ? "" : ", ") + t.name + " (" + t.type + ")";
    throw InputError(Issue{(bag.dir / kRos2MetadataFile).string(), "topic " + topic, "",
                           "not in the bag; it has " + (names.empty() ? std::string("no topics") : names)});
  }
  std::vector<std::unique_ptr<BagDatabase>> dbs;
  // (timestamp, file index, row id) of every message, sorted: the bag's order.
  std::vector<std::tuple<int64_t, size_t, int64_t>> keys;
  for (size_t f = 0; f < bag.db_files.size(); ++f) {
    dbs.push_back(std::make_unique<BagDatabase>(bag.db_files[f]));
    Statement s(dbs.back()->Prepare(
        "SELECT m.id, m.timestamp FROM messages m JOIN topics t ON t.id = m.topic_id WHERE t.name = ?1"));
    sqlite3_bind_text(s.stmt, 1, topic.c_str(), -1, SQLITE_TRANSIENT);
    int rc;
    while ((rc = sqlite3_step(s.stmt)) == SQLITE_ROW) {
      keys.emplace_back(sqlite3_column_int64(s.stmt, 1), f, sqlite3_column_int64(s.stmt, 0));
    }
    if (rc != SQLITE_DONE) dbs.back()->Fail("reading the messages of " + topic);
  }
  std::sort(keys.begin(), keys.end());
  std::vector<std::unique_ptr<Statement>> fetch;
  for (const auto& db : dbs)
    fetch.push_back(std::make_unique<Statement>(db->Prepare("SELECT data FROM messages WHERE id = ?1")));
  for (size_t i = 0; i < keys.size(); ++i) {
    const auto& [timestamp, f, row] = keys[i];
    sqlite3_stmt* s = fetch[f]->stmt;
    sqlite3_reset(s);
    sqlite3_bind_int64(s, 1, row);
    if (sqlite3_step(s) != SQLITE_ROW) dbs[f]->Fail("reading message row " + std::to_string(row));
    const void* blob = sqlite3_column_blob(s, 0);
    const int size = sqlite3_column_bytes(s, 0);
    Ros2Message m;
    m.index = static_cast<int64_t>(i);
    m.timestamp_ns = timestamp;
    m.file = bag.db_files[f];
    m.row_id = row;
    m.data = {static_cast<const uint8_t*>(blob), static_cast<size_t>(size)};
    fn(m);
  }
}

}  // namespace seereach
