#pragma once
// ROS 2 bags in rosbag2's SQLite storage (a directory with metadata.yaml and
// one or more .db3 files), and the CDR decoding of the messages the ROS 2
// importer reads (docs/importers.md, "seereach import ros2").
//
// CDR. rosbag2 stores each message as it went over the wire: a 4-byte
// encapsulation header (0x00 0x01 little endian, 0x00 0x00 big endian, then
// two option bytes) and the fields in the order of the .msg definition.
// Every primitive is aligned to its own size (at most 8) counted from the
// byte after the header; a string is a uint32 length that counts its NUL,
// the bytes and the NUL; a sequence is a uint32 count and the elements; a
// fixed array is the elements alone. CdrReader checks every read against
// the buffer's end and names the field it was reading, so a truncated or
// corrupt message is reported with its field and byte offset, never read
// past.

#include <array>
#include <cstdint>
#include <filesystem>
#include <functional>
#include <span>
#include <stdexcept>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace seereach {

// A message that does not decode: the field being read, the byte offset
// (from the start of the message, header included) and what is wrong.
class CdrError : public std::runtime_error {
 public:
  CdrError(std::string field, size_t offset, const std::string& what);
  const std::string& field() const { return field_; }
  size_t offset() const { return offset_; }

 private:
  std::string field_;
  size_t offset_;
};

class CdrReader {
 public:
  // Reads the encapsulation header; throws CdrError for a buffer shorter
  // than 4 bytes or a representation other than plain CDR (LE or BE).
  explicit CdrReader(std::span<const uint8_t> data);

  uint8_t U8(const std::string& field);
  bool Bool(const std::string& field);
  uint32_t U32(const std::string& field);
  int32_t I32(const std::string& field);
  double F64(const std::string& field);
  std::string String(const std::string& field);
  // uint32 count, then the elements; the count is checked against the bytes
  // left before anything is allocated.
  std::vector<double> F64Sequence(const std::string& field);
  std::span<const uint8_t> U8Sequence(const std::string& field);
  // A sequence count (for sequences of structures), checked against the
  // bytes left given the smallest encoded size of one element.
  uint32_t SequenceCount(const std::string& field, size_t min_element_bytes);

  size_t offset() const { return pos_; }  // from the start of the message
  size_t remaining() const { return data_.size() - pos_; }
  bool little_endian() const { return little_endian_; }

 private:
  void Align(size_t n, const std::string& field);
  const uint8_t* Take(size_t n, const std::string& field);
  template <typename T>
  T Primitive(const std::string& field);

  std::span<const uint8_t> data_;
  size_t pos_ = 0;
  bool little_endian_ = true;
};

// ---- The messages (field names as in their .msg definitions) ----

struct RosTime {  // builtin_interfaces/msg/Time
  int32_t sec = 0;
  uint32_t nanosec = 0;
  int64_t Nanoseconds() const { return int64_t{sec} * 1000000000 + nanosec; }
};

struct RosHeader {  // std_msgs/msg/Header
  RosTime stamp;
  std::string frame_id;
};

struct RosImage {  // sensor_msgs/msg/Image
  RosHeader header;
  uint32_t height = 0;
  uint32_t width = 0;
  std::string encoding;
  uint8_t is_bigendian = 0;
  uint32_t step = 0;              // bytes per row
  std::span<const uint8_t> data;  // points into the buffer given to the decoder
};

struct RosCameraInfo {  // sensor_msgs/msg/CameraInfo
  RosHeader header;
  uint32_t height = 0;
  uint32_t width = 0;
  std::string distortion_model;
  std::vector<double> d;
  std::array<double, 9> k{};  // row-major 3x3
  std::array<double, 9> r{};
  std::array<double, 12> p{};  // row-major 3x4
  uint32_t binning_x = 0;
  uint32_t binning_y = 0;
  uint32_t roi_x_offset = 0, roi_y_offset = 0, roi_height = 0, roi_width = 0;
  bool roi_do_rectify = false;
};

struct RosTransformStamped {   // geometry_msgs/msg/TransformStamped
  RosHeader header;            // header.frame_id: the parent frame
  std::string child_frame_id;  // the transform maps child coordinates into the parent
  Eigen::Vector3d translation = Eigen::Vector3d::Zero();
  Eigen::Quaterniond rotation = Eigen::Quaterniond::Identity();  // as stored (not normalised)
};

// Decoders against the definitions above; throw CdrError naming the field
// (e.g. "transforms[2].transform.rotation.w") on truncated or malformed
// data. Trailing bytes after the last field are allowed (CDR pads messages
// to 4 bytes, and newer distributions may append fields).
RosImage DecodeRosImage(std::span<const uint8_t> data);
// The image's pixels point into the buffer: a temporary one would leave
// them dangling (AddressSanitizer found a test doing it).
RosImage DecodeRosImage(std::vector<uint8_t>&& data) = delete;
RosCameraInfo DecodeRosCameraInfo(std::span<const uint8_t> data);
std::vector<RosTransformStamped> DecodeRosTfMessage(std::span<const uint8_t> data);  // tf2_msgs/msg/TFMessage

inline constexpr const char* kRosImageType = "sensor_msgs/msg/Image";
inline constexpr const char* kRosCameraInfoType = "sensor_msgs/msg/CameraInfo";
inline constexpr const char* kRosTfMessageType = "tf2_msgs/msg/TFMessage";

// ---- The bag ----

inline constexpr const char* kRos2MetadataFile = "metadata.yaml";

struct Ros2Topic {
  std::string name;
  std::string type;                  // e.g. "sensor_msgs/msg/Image"
  std::string serialization_format;  // "cdr"
  int64_t message_count = 0;         // rows in the .db3 files
};

// What metadata.yaml says, checked: rosbag2_bagfile_information with a
// version, storage_identifier sqlite3, relative_file_paths, topics with
// name, type and serialization_format. Throws InputError naming `file`
// and the YAML key.
struct Ros2Metadata {
  int version = 0;
  std::string storage_identifier;
  std::string compression_format;  // empty: uncompressed (the only kind read)
  std::vector<std::string> relative_file_paths;
  std::vector<Ros2Topic> topics;  // message_count as metadata.yaml states it
};
Ros2Metadata ParseRos2Metadata(const std::string& yaml_text, const std::string& file);

struct Ros2Bag {
  std::filesystem::path dir;
  Ros2Metadata metadata;
  std::vector<std::filesystem::path> db_files;  // dir / relative_file_paths
  std::vector<Ros2Topic> topics;                // from the .db3 files' topics tables (counts: rows), by name

  const Ros2Topic* FindTopic(const std::string& name) const;
};

// Reads metadata.yaml and the topics tables of every .db3 file. The files
// are opened read-only and immutable (a bag shipped without its -wal/-shm
// files is read as is, and nothing is written next to it). Throws
// InputError naming the file: missing files, another storage plugin
// (mcap), compression, a file that is not SQLite or has no topics/messages
// table, a topic whose type or serialization format differs between
// metadata.yaml and the database, or that is not CDR.
Ros2Bag OpenRos2Bag(const std::filesystem::path& dir);

// One stored message of a topic.
struct Ros2Message {
  int64_t index = 0;              // 0-based position in the topic, in time order
  int64_t timestamp_ns = 0;       // the recording time (not the header stamp)
  std::filesystem::path file;     // the .db3 that holds it
  int64_t row_id = 0;             // its id in that file's messages table
  std::span<const uint8_t> data;  // valid during the callback only
};

// Calls `fn` for every message of `topic` in recording-time order (ties by
// file, then row id). Throws InputError naming the file for an unknown
// topic or a database error.
void ForEachRos2Message(const Ros2Bag& bag, const std::string& topic,
                        const std::function<void(const Ros2Message&)>& fn);

}  // namespace seereach
