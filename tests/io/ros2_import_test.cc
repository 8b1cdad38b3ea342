// ROS 2 bag import: the CDR decoder against an independent encoder written
// here (both byte orders, every cut of a message), the bag reader on real
// bags from public repositories (tests/support/fixtures.h, docs/testing.md;
// skipped when absent), and the whole import on bags this test
// writes (SQLite + CDR): image encodings, depth, and poses from a tf chain
// checked against the closed form of the trajectory, plus the errors a bad
// bag must give (topic, message index, field).

#include <cmath>
#include <cstring>
#include <numbers>

#include <gtest/gtest.h>
#include <sqlite3.h>
#include <opencv2/calib3d.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/atomic_file.h"
#include "core/camera_model.h"
#include "core/error.h"
#include "core/json.h"
#include "core/session.h"
#include "core/session_validate.h"
#include "io/ros2_bag.h"
#include "io/ros2_import.h"
#include "tests/support/fixtures.h"
#include "tests/support/temp_dir.h"

namespace fs = std::filesystem;

namespace seereach {
namespace {

using test_support::TempDir;

const fs::path kFixtures = test_support::ThirdPartyFixture("ros2_bag");

#define REQUIRE_FIXTURE(dir) \
  if (!fs::is_directory(kFixtures / (dir))) GTEST_SKIP() << "fixture " << (kFixtures / (dir)) << " is absent"

// ---- An independent CDR encoder (XCDR1, as rmw writes it) ----
class CdrWriter {
 public:
  explicit CdrWriter(bool little_endian = true) : le_(little_endian) {
    out_ = {0x00, static_cast<uint8_t>(le_ ? 0x01 : 0x00), 0x00, 0x00};
  }
  void U8(uint8_t v) { out_.push_back(v); }
  void U32(uint32_t v) { Put(&v, 4); }
  void I32(int32_t v) { Put(&v, 4); }
  void F64(double v) { Put(&v, 8); }
  void String(const std::string& s) {
    U32(static_cast<uint32_t>(s.size() + 1));
    out_.insert(out_.end(), s.begin(), s.end());
    out_.push_back(0);
  }
  void Bytes(const std::vector<uint8_t>& b) {
    U32(static_cast<uint32_t>(b.size()));
    out_.insert(out_.end(), b.begin(), b.end());
  }
  void Header(int64_t stamp_ns, const std::string& frame) {
    I32(static_cast<int32_t>(stamp_ns / 1000000000));
    U32(static_cast<uint32_t>(stamp_ns % 1000000000));
    String(frame);
  }
  const std::vector<uint8_t>& bytes() const { return out_; }

 private:
  void Put(const void* v, size_t n) {
    while ((out_.size() - 4) % n != 0) out_.push_back(0xAA);  // padding bytes are not read
    uint8_t b[8];
    std::memcpy(b, v, n);
    if (!le_) std::reverse(b, b + n);
    out_.insert(out_.end(), b, b + n);
  }
  bool le_;
  std::vector<uint8_t> out_;
};

std::vector<uint8_t> EncodeImage(int64_t stamp_ns, const std::string& frame, uint32_t w, uint32_t h,
                                 const std::string& encoding, uint32_t step, const std::vector<uint8_t>& data,
                                 bool little_endian = true, uint8_t is_bigendian = 0) {
  CdrWriter c(little_endian);
  c.Header(stamp_ns, frame);
  c.U32(h);
  c.U32(w);
  c.String(encoding);
  c.U8(is_bigendian);
  c.U32(step);
  c.Bytes(data);
  return c.bytes();
}

struct Intrinsics {
  double fx = 500, fy = 510, cx = 31.5, cy = 23.25;
  std::string model = "plumb_bob";
  std::vector<double> d = {0.1, -0.05, 0.001, -0.002, 0.01};
};

std::vector<uint8_t> EncodeCameraInfo(int64_t stamp_ns, const std::string& frame, uint32_t w, uint32_t h,
                                      const Intrinsics& in, bool little_endian = true) {
  CdrWriter c(little_endian);
  c.Header(stamp_ns, frame);
  c.U32(h);
  c.U32(w);
  c.String(in.model);
  c.U32(static_cast<uint32_t>(in.d.size()));
  for (double v : in.d) c.F64(v);
  for (double v : {in.fx, 0.0, in.cx, 0.0, in.fy, in.cy, 0.0, 0.0, 1.0}) c.F64(v);
  for (double v : {1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0}) c.F64(v);
  for (double v : {in.fx, 0.0, in.cx, 0.0, 0.0, in.fy, in.cy, 0.0, 0.0, 0.0, 1.0, 0.0}) c.F64(v);
  c.U32(0);
  c.U32(0);
  for (int i = 0; i < 4; ++i) c.U32(0);
  c.U8(0);
  return c.bytes();
}

struct Tf {
  int64_t stamp_ns;
  std::string parent, child;
  Eigen::Vector3d t;
  Eigen::Quaterniond q;
};

std::vector<uint8_t> EncodeTf(const std::vector<Tf>& tfs, bool little_endian = true) {
  CdrWriter c(little_endian);
  c.U32(static_cast<uint32_t>(tfs.size()));
  for (const Tf& tf : tfs) {
    c.Header(tf.stamp_ns, tf.parent);
    c.String(tf.child);
    for (double v : {tf.t.x(), tf.t.y(), tf.t.z(), tf.q.x(), tf.q.y(), tf.q.z(), tf.q.w()}) c.F64(v);
  }
  return c.bytes();
}

// ---- A bag writer: rosbag2's sqlite3 schema (topics, messages) ----
struct BagMessage {
  std::string topic;
  int64_t timestamp_ns;
  std::vector<uint8_t> data;
};

void WriteBag(const fs::path& dir, const std::vector<std::pair<std::string, std::string>>& topics,
              const std::vector<BagMessage>& messages) {
  fs::create_directories(dir);
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open((dir / "bag_0.db3").c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db,
                         "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
                         "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
                         "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
                         "timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  std::string yaml =
      "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n  relative_file_paths:\n"
      "    - bag_0.db3\n  compression_format: \"\"\n  compression_mode: \"\"\n  topics_with_message_count:\n";
  for (size_t i = 0; i < topics.size(); ++i) {
    const std::string sql = "INSERT INTO topics VALUES(" + std::to_string(i + 1) + ", '" + topics[i].first + "', '" +
                            topics[i].second + "', 'cdr', '')";
    ASSERT_EQ(sqlite3_exec(db, sql.c_str(), nullptr, nullptr, nullptr), SQLITE_OK);
    int count = 0;
    for (const BagMessage& m : messages) count += m.topic == topics[i].first;
    yaml += "    - topic_metadata:\n        name: " + topics[i].first + "\n        type: " + topics[i].second +
            "\n        serialization_format: cdr\n        offered_qos_profiles: \"\"\n      message_count: " +
            std::to_string(count) + "\n";
  }
  ASSERT_EQ(sqlite3_exec(db, "BEGIN", nullptr, nullptr, nullptr), SQLITE_OK);  // one commit, as rosbag2 batches
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(
      sqlite3_prepare_v2(db, "INSERT INTO messages(topic_id, timestamp, data) VALUES(?1, ?2, ?3)", -1, &stmt, nullptr),
      SQLITE_OK);
  for (const BagMessage& m : messages) {
    int64_t topic_id = 0;
    for (size_t i = 0; i < topics.size(); ++i) {
      if (topics[i].first == m.topic) topic_id = static_cast<int64_t>(i + 1);
    }
    ASSERT_NE(topic_id, 0) << m.topic;
    sqlite3_reset(stmt);
    sqlite3_bind_int64(stmt, 1, topic_id);
    sqlite3_bind_int64(stmt, 2, m.timestamp_ns);
    sqlite3_bind_blob(stmt, 3, m.data.data(), static_cast<int>(m.data.size()), SQLITE_TRANSIENT);
    ASSERT_EQ(sqlite3_step(stmt), SQLITE_DONE);
  }
  sqlite3_finalize(stmt);
  ASSERT_EQ(sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr), SQLITE_OK);
  sqlite3_close(db);
  AtomicWriteFile(dir / "metadata.yaml", yaml);
}

std::string ErrorText(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const InputError& e) {
    return e.what();
  }
  return "(no InputError)";
}

// ---- CDR ----

TEST(Ros2Cdr, DecodesWhatAnIndependentEncoderWritesInBothByteOrders) {
  for (const bool le : {true, false}) {
    const std::vector<uint8_t> pixels = {1, 2, 3, 4, 5, 6};
    const std::vector<uint8_t> message = EncodeImage(1234567890123, "cam_optical_frame", 2, 1, "rgb8", 6, pixels, le);
    const RosImage img = DecodeRosImage(message);
    EXPECT_EQ(img.header.stamp.sec, 1234);
    EXPECT_EQ(img.header.stamp.nanosec, 567890123u);
    EXPECT_EQ(img.header.frame_id, "cam_optical_frame");
    EXPECT_EQ(img.width, 2u);
    EXPECT_EQ(img.height, 1u);
    EXPECT_EQ(img.encoding, "rgb8");
    EXPECT_EQ(img.step, 6u);
    EXPECT_EQ(std::vector<uint8_t>(img.data.begin(), img.data.end()), pixels);

    const Intrinsics in;
    const RosCameraInfo ci = DecodeRosCameraInfo(EncodeCameraInfo(5, "cam", 64, 48, in, le));
    EXPECT_EQ(ci.width, 64u);
    EXPECT_EQ(ci.distortion_model, "plumb_bob");
    EXPECT_EQ(ci.d, in.d);
    EXPECT_EQ(ci.k[0], in.fx);
    EXPECT_EQ(ci.k[5], in.cy);
    EXPECT_EQ(ci.p[10], 1.0);

    const Eigen::Quaterniond q(Eigen::AngleAxisd(0.3, Eigen::Vector3d(1, 2, 3).normalized()));
    const auto tfs = DecodeRosTfMessage(EncodeTf({{7, "a", "b", {1, -2, 3.5}, q}, {8, "b", "c", {0, 0, 1}, q}}, le));
    ASSERT_EQ(tfs.size(), 2u);
    EXPECT_EQ(tfs[1].header.frame_id, "b");
    EXPECT_EQ(tfs[1].child_frame_id, "c");
    EXPECT_EQ(tfs[0].translation, Eigen::Vector3d(1, -2, 3.5));
    EXPECT_EQ(tfs[0].rotation.coeffs(), q.coeffs());
  }
}

TEST(Ros2Cdr, EveryCutOfAMessageIsAnErrorNamingAField) {
  const std::vector<uint8_t> image = EncodeImage(1, "frame", 2, 2, "mono8", 2, {1, 2, 3, 4});
  const std::vector<uint8_t> info = EncodeCameraInfo(1, "frame", 2, 2, Intrinsics{});
  const Eigen::Quaterniond q = Eigen::Quaterniond::Identity();
  const std::vector<uint8_t> tf = EncodeTf({{1, "a", "b", {1, 2, 3}, q}});
  for (size_t n = 0; n < image.size(); ++n) {
    try {
      DecodeRosImage({image.data(), n});
      ADD_FAILURE() << "image cut at " << n << " decoded";
    } catch (const CdrError& e) {
      EXPECT_FALSE(e.field().empty());
      EXPECT_LE(e.offset(), n);
    }
  }
  for (size_t n = 0; n < info.size(); ++n) EXPECT_THROW(DecodeRosCameraInfo({info.data(), n}), CdrError) << n;
  for (size_t n = 0; n < tf.size(); ++n) EXPECT_THROW(DecodeRosTfMessage({tf.data(), n}), CdrError) << n;
  // The field is the one being read when the data ran out.
  const size_t encoding_at = 4 + 8 + 4 + 6 + 2 + 8 + 4;  // header, stamp, frame_id ("frame\0"), pad, h, w, length
  try {
    DecodeRosImage({image.data(), encoding_at + 2});
    FAIL();
  } catch (const CdrError& e) {
    EXPECT_EQ(e.field(), "encoding");
  }
  try {
    DecodeRosTfMessage({tf.data(), tf.size() - 3});
    FAIL();
  } catch (const CdrError& e) {
    EXPECT_EQ(e.field(), "transforms[0].transform.rotation.w");
  }
  // Frames end up in session.json: a string must be UTF-8.
  const std::vector<uint8_t> utf8 = EncodeImage(1, "caméra_optical_frame", 1, 1, "mono8", 1, {7});
  EXPECT_EQ(DecodeRosImage(utf8).header.frame_id, "caméra_optical_frame");
  const std::vector<uint8_t> not_utf8 = EncodeImage(1, "cam\xff", 1, 1, "mono8", 1, {7});
  try {
    DecodeRosImage(not_utf8);
    FAIL();
  } catch (const CdrError& e) {
    EXPECT_EQ(e.field(), "header.frame_id");
    EXPECT_NE(std::string(e.what()).find("not valid UTF-8"), std::string::npos);
  }
  // A sequence count larger than the bytes left is refused before allocating.
  std::vector<uint8_t> huge = {0x00, 0x01, 0x00, 0x00, 0xff, 0xff, 0xff, 0x7f};
  EXPECT_THROW(DecodeRosTfMessage(huge), CdrError);
  std::vector<uint8_t> xcdr2 = {0x00, 0x07, 0x00, 0x00, 0, 0, 0, 0};
  EXPECT_THROW(DecodeRosTfMessage(xcdr2), CdrError);
}

// ---- tf ----

TEST(Ros2Tf, InterpolatesAndComposesAsTheClosedForm) {
  TfBuffer tf;
  const auto rz = [](double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ())); };
  // odom -> base: translation (t, 2t, 0) m and yaw 0.5 t rad at t = 0, 1 s; base -> cam static.
  for (int i = 0; i <= 1; ++i) {
    ASSERT_EQ(tf.Add({{{i, 0}, "odom"}, "base", {1.0 * i, 2.0 * i, 0}, rz(0.5 * i)}, false), "");
  }
  const Eigen::Quaterniond q_cam(Eigen::AngleAxisd(-std::numbers::pi / 2, Eigen::Vector3d::UnitX()));
  ASSERT_EQ(tf.Add({{{0, 0}, "base"}, "cam", {0.1, 0, 0.3}, q_cam}, true), "");
  ASSERT_EQ(tf.Add({{{0, 0}, "map"}, "odom", {5, 0, 0}, rz(0)}, true), "");
  std::string why;
  const std::optional<Pose> p = tf.Lookup("map", "cam", 250000000, &why);
  ASSERT_TRUE(p) << why;
  const double t = 0.25;
  const Eigen::Vector3d expect_t =
      Eigen::Vector3d(5, 0, 0) + Eigen::Vector3d(t, 2 * t, 0) + rz(0.5 * t) * Eigen::Vector3d(0.1, 0, 0.3);
  const Eigen::Quaterniond expect_q = rz(0.5 * t) * q_cam;
  EXPECT_LT((p->translation - expect_t).norm(), 1e-12);
  EXPECT_LT(p->rotation.angularDistance(expect_q), 1e-12);
  // The inverse direction, and a lookup between two leaves of one tree.
  const std::optional<Pose> inv = tf.Lookup("cam", "map", 250000000, &why);
  ASSERT_TRUE(inv);
  EXPECT_LT((inv->Inverse().translation - expect_t).norm(), 1e-12);
  // No extrapolation, unknown frames, disconnected trees: errors that say so.
  EXPECT_FALSE(tf.Lookup("map", "cam", 1000000001, &why));
  EXPECT_NE(why.find("after the last"), std::string::npos) << why;
  EXPECT_FALSE(tf.Lookup("map", "nowhere", 0, &why));
  EXPECT_NE(why.find("'nowhere' is not in the tf tree"), std::string::npos) << why;
  ASSERT_EQ(tf.Add({{{0, 0}, "elsewhere"}, "island", {0, 0, 0}, rz(0)}, true), "");
  EXPECT_FALSE(tf.Lookup("map", "island", 0, &why));
  EXPECT_NE(why.find("not connected"), std::string::npos) << why;
  // A second parent, a non-unit quaternion.
  EXPECT_NE(tf.Add({{{0, 0}, "map"}, "base", {0, 0, 0}, rz(0)}, false).find("already has parent"), std::string::npos);
  EXPECT_NE(tf.Add({{{0, 0}, "map"}, "x", {0, 0, 0}, Eigen::Quaterniond(2, 0, 0, 0)}, false).find("not a unit"),
            std::string::npos);
}

// ---- Real bags ----

constexpr int kW = 8, kH = 6;

// Colour pixel (x, y) of image i, channel c in RGB order.
uint8_t Pixel(int i, int x, int y, int c) { return static_cast<uint8_t>(17 * i + 31 * x + 7 * y + 80 * c); }

std::vector<uint8_t> ColourData(int i, const std::string& encoding, uint32_t step) {
  std::vector<uint8_t> d(static_cast<size_t>(step) * kH, 0);
  for (int y = 0; y < kH; ++y) {
    for (int x = 0; x < kW; ++x) {
      if (encoding == "mono8") {
        d[y * step + x] = Pixel(i, x, y, 0);
      } else {
        for (int c = 0; c < 3; ++c) {
          const int ch = encoding == "rgb8" ? c : 2 - c;  // bgr8 stores blue first
          d[y * step + 3 * x + ch] = Pixel(i, x, y, c);
        }
      }
    }
  }
  return d;
}

// A camera 0.3 m up and 0.1 m forward on base_link, looking along its x axis.
Pose CamInBaseForEvo() {
  Pose p;
  p.translation = Eigen::Vector3d(0.1, 0, 0.3);
  p.rotation = Eigen::Quaterniond(-0.5, 0.5, -0.5, 0.5);
  return p;
}

TEST(Ros2RealBags, EvoTfExampleDecodesAndLookupsReproduceTheSamples) {
  REQUIRE_FIXTURE("evo_tf_example");
  const Ros2Bag bag = OpenRos2Bag(kFixtures / "evo_tf_example");
  EXPECT_EQ(bag.metadata.version, 8);
  ASSERT_NE(bag.FindTopic("/tf"), nullptr);
  EXPECT_EQ(bag.FindTopic("/tf")->message_count, 517);
  EXPECT_EQ(bag.FindTopic("/tf_static")->message_count, 1);
  TfBuffer tf;
  std::vector<RosTransformStamped> dynamic;
  int64_t last = INT64_MIN;
  for (const auto& entry : {std::pair{"/tf_static", true}, std::pair{"/tf", false}}) {
    const std::string topic = entry.first;
    const bool is_static = entry.second;
    ForEachRos2Message(bag, topic, [&](const Ros2Message& m) {
      if (!is_static) {
        EXPECT_GE(m.timestamp_ns, last);
        last = m.timestamp_ns;
      }
      for (const RosTransformStamped& t : DecodeRosTfMessage(m.data)) {
        EXPECT_NEAR(t.rotation.norm(), 1.0, 1e-6);
        ASSERT_EQ(tf.Add(t, is_static), "");
        if (!is_static) dynamic.push_back(t);
      }
    });
  }
  ASSERT_GE(dynamic.size(), 517u);
  EXPECT_TRUE(tf.HasFrame("odom"));
  EXPECT_TRUE(tf.HasFrame("base_link"));
  // At a sample's own stamp the lookup is that sample; half-way between two
  // samples of one edge it is their lerp / slerp.
  std::map<std::string, std::vector<const RosTransformStamped*>> by_edge;
  for (const auto& t : dynamic) by_edge[t.header.frame_id + ">" + t.child_frame_id].push_back(&t);
  for (const auto& [edge, samples] : by_edge) {
    for (size_t i = 0; i + 1 < samples.size(); i += 50) {
      const RosTransformStamped& a = *samples[i];
      const RosTransformStamped& b = *samples[i + 1];
      std::string why;
      const auto at = tf.Lookup(a.header.frame_id, a.child_frame_id, a.header.stamp.Nanoseconds(), &why);
      ASSERT_TRUE(at) << why;
      EXPECT_LT((at->translation - a.translation).norm(), 1e-12);
      EXPECT_LT(at->rotation.angularDistance(a.rotation.normalized()), 1e-9);
      const int64_t ta = a.header.stamp.Nanoseconds(), tb = b.header.stamp.Nanoseconds();
      if (tb <= ta) continue;
      const auto mid = tf.Lookup(a.header.frame_id, a.child_frame_id, ta + (tb - ta) / 2, &why);
      ASSERT_TRUE(mid) << why;
      const double alpha = static_cast<double>((tb - ta) / 2) / static_cast<double>(tb - ta);
      EXPECT_LT((mid->translation - ((1 - alpha) * a.translation + alpha * b.translation)).norm(), 1e-12);
      EXPECT_LT(mid->rotation.angularDistance(a.rotation.normalized().slerp(alpha, b.rotation.normalized())), 1e-9);
    }
  }
}

TEST(Ros2RealBags, ImagesBagDecodesAndImportNamesTheMissingCalibration) {
  REQUIRE_FIXTURE("ros2bag_tools_images_bag");
  const fs::path dir = kFixtures / "ros2bag_tools_images_bag";
  const Ros2Bag bag = OpenRos2Bag(dir);
  std::vector<int64_t> stamps;
  ForEachRos2Message(bag, "/image", [&](const Ros2Message& m) {
    const RosImage img = DecodeRosImage(m.data);
    EXPECT_EQ(img.encoding, "mono8");
    EXPECT_EQ(img.width, 2u);
    EXPECT_EQ(img.height, 2u);
    EXPECT_EQ(img.header.frame_id, "camera_optical_frame");
    EXPECT_EQ(std::vector<uint8_t>(img.data.begin(), img.data.end()), (std::vector<uint8_t>{0, 128, 128, 255}));
    stamps.push_back(img.header.stamp.Nanoseconds());
  });
  // The writer stored 1 s and 2 s as sec = 0, nanosec = 10^9 and 2 x 10^9.
  EXPECT_EQ(stamps, (std::vector<int64_t>{0, 1000000000, 2000000000}));
  TempDir temp;
  Ros2ImportOptions o;
  o.bag_dir = dir;
  o.output_dir = temp.path() / "s";
  const std::string e = ErrorText([&] { ImportRos2Bag(o); });
  EXPECT_NE(e.find("no camera calibration"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(o.output_dir));
}

TEST(Ros2RealBags, RosbagsTestBagMessagesDecodeAndItsInconsistentImageIsReported) {
  REQUIRE_FIXTURE("rosbags_rs_test_bag_sqlite3");
  const fs::path dir = kFixtures / "rosbags_rs_test_bag_sqlite3";
  const Ros2Bag bag = OpenRos2Bag(dir);
  EXPECT_EQ(bag.topics.size(), 94u);
  int n = 0;
  ForEachRos2Message(bag, "/test/sensor_msgs/camera_info", [&](const Ros2Message& m) {
    const RosCameraInfo ci = DecodeRosCameraInfo(m.data);
    EXPECT_EQ(ci.width, 640u);
    EXPECT_EQ(ci.height, 480u);
    EXPECT_EQ(ci.distortion_model, "plumb_bob");
    EXPECT_EQ(ci.d, (std::vector<double>{0.1, -0.2, 0.001, 0.002, 0.0}));
    ++n;
  });
  EXPECT_EQ(n, 2);
  ForEachRos2Message(bag, "/test/tf2_msgs/tf_message", [&](const Ros2Message& m) {
    const auto tfs = DecodeRosTfMessage(m.data);
    ASSERT_EQ(tfs.size(), 1u);
    EXPECT_EQ(tfs[0].header.frame_id, "test_frame");
    EXPECT_EQ(tfs[0].child_frame_id, "child_frame");
    EXPECT_EQ(tfs[0].translation, Eigen::Vector3d(1, 2, 3));
  });
  // Its Image holds 30 bytes for a 640x480 rgb8 header (random test content).
  TempDir temp;
  Ros2ImportOptions o;
  o.bag_dir = dir;
  o.output_dir = temp.path() / "s";
  o.image_topic = "/test/sensor_msgs/image";
  o.camera_info_topic = "/test/sensor_msgs/camera_info";
  o.tf_topic = "/test/tf2_msgs/tf_message";
  const std::string e = ErrorText([&] { ImportRos2Bag(o); });
  EXPECT_NE(e.find("topic /test/sensor_msgs/image message 0"), std::string::npos) << e;
  EXPECT_NE(e.find("field data: data holds 30 bytes, step x height = 1920 x 480"), std::string::npos) << e;
  EXPECT_FALSE(fs::exists(o.output_dir));
}

TEST(Ros2RealBags, WalBagShippedWithoutItsWalFilesOpensReadOnly) {
  REQUIRE_FIXTURE("rosbag2_py_talker");
  const fs::path dir = kFixtures / "rosbag2_py_talker";
  const Ros2Bag bag = OpenRos2Bag(dir);
  EXPECT_EQ(bag.metadata.version, 4);
  ASSERT_NE(bag.FindTopic("/topic"), nullptr);
  EXPECT_EQ(bag.FindTopic("/topic")->type, "std_msgs/msg/String");
  EXPECT_EQ(bag.FindTopic("/topic")->message_count, 10);
  int n = 0;
  ForEachRos2Message(bag, "/topic", [&](const Ros2Message&) { ++n; });
  EXPECT_EQ(n, 10);
  EXPECT_FALSE(fs::exists(dir / "talker.db3-shm"));
  EXPECT_FALSE(fs::exists(dir / "talker.db3-wal"));
}

// Real tf from evo's bag (odom -> base_footprint moving, base_footprint ->
// base_link static), copied byte for byte into a bag that adds a camera on
// base_link and images between and at the real samples: the whole import
// on real transforms, checked against composing the decoded samples here.
TEST(Ros2RealBags, ImportOnEvoRealTfComposesTheChain) {
  REQUIRE_FIXTURE("evo_tf_example");
  const fs::path db_file = kFixtures / "evo_tf_example" / "tf_example.db3";
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open_v2(("file:" + fs::absolute(db_file).string() + "?immutable=1").c_str(), &db,
                            SQLITE_OPEN_READONLY | SQLITE_OPEN_URI, nullptr),
            SQLITE_OK);
  sqlite3_stmt* stmt = nullptr;
  ASSERT_EQ(sqlite3_prepare_v2(db,
                               "SELECT t.name, m.timestamp, m.data FROM messages m JOIN topics t ON t.id = m.topic_id "
                               "ORDER BY m.timestamp, m.id",
                               -1, &stmt, nullptr),
            SQLITE_OK);
  std::vector<BagMessage> messages;
  while (sqlite3_step(stmt) == SQLITE_ROW) {
    const auto* blob = static_cast<const uint8_t*>(sqlite3_column_blob(stmt, 2));
    messages.push_back({reinterpret_cast<const char*>(sqlite3_column_text(stmt, 0)), sqlite3_column_int64(stmt, 1),
                        std::vector<uint8_t>(blob, blob + sqlite3_column_bytes(stmt, 2))});
  }
  sqlite3_finalize(stmt);
  sqlite3_close(db);
  ASSERT_EQ(messages.size(), 518u);
  // The samples of the moving edge, and the static one.
  std::vector<RosTransformStamped> footprint;
  std::optional<RosTransformStamped> link;
  for (const BagMessage& m : messages) {
    for (const RosTransformStamped& t : DecodeRosTfMessage(m.data)) {
      if (m.topic == "/tf_static") link = t;
      if (m.topic == "/tf" && t.child_frame_id == "base_footprint") footprint.push_back(t);
    }
  }
  ASSERT_TRUE(link);
  ASSERT_EQ(link->child_frame_id, "base_link");
  ASSERT_GT(footprint.size(), 300u);
  const Pose cam = CamInBaseForEvo();
  messages.push_back({"/tf_static", messages.front().timestamp_ns,
                      EncodeTf({{0, "base_link", "cam_optical_frame", cam.translation, cam.rotation}})});
  // Images at sample 100's own stamp and half-way between samples 300 and 301.
  const int64_t t_at = footprint[100].header.stamp.Nanoseconds();
  const int64_t t_a = footprint[300].header.stamp.Nanoseconds(), t_b = footprint[301].header.stamp.Nanoseconds();
  ASSERT_LT(t_a, t_b);
  const int64_t t_mid = t_a + (t_b - t_a) / 2;
  for (const int64_t t : {t_at, t_mid}) {
    messages.push_back({"/cam/camera_info", t, EncodeCameraInfo(t, "cam_optical_frame", kW, kH, Intrinsics{})});
    messages.push_back({"/cam/image_raw", t,
                        EncodeImage(t, "cam_optical_frame", kW, kH, "rgb8", 3 * kW, ColourData(0, "rgb8", 3 * kW))});
  }
  TempDir temp;
  WriteBag(temp.path() / "bag",
           {{"/tf_static", kRosTfMessageType},
            {"/tf", kRosTfMessageType},
            {"/cam/image_raw", kRosImageType},
            {"/cam/camera_info", kRosCameraInfoType}},
           messages);
  Ros2ImportOptions o;
  o.bag_dir = temp.path() / "bag";
  o.output_dir = temp.path() / "session";
  const Ros2ImportSummary summary = ImportRos2Bag(o);
  EXPECT_EQ(summary.world_frame, "odom");
  EXPECT_EQ(summary.num_views, 2);
  const Session s = LoadSession(o.output_dir);
  const auto as_pose = [](const RosTransformStamped& t) {
    Pose p;
    p.translation = t.translation;
    p.rotation = t.rotation.normalized();
    return p;
  };
  const double alpha = static_cast<double>(t_mid - t_a) / static_cast<double>(t_b - t_a);
  Pose mid;
  mid.translation = (1 - alpha) * footprint[300].translation + alpha * footprint[301].translation;
  mid.rotation = as_pose(footprint[300]).rotation.slerp(alpha, as_pose(footprint[301]).rotation);
  const Pose expect[2] = {as_pose(footprint[100]) * as_pose(*link) * cam, mid * as_pose(*link) * cam};
  for (int i = 0; i < 2; ++i) {
    EXPECT_LT((s.views[i].world_from_cam.translation - expect[i].translation).norm(), 1e-9) << i;
    EXPECT_LT(s.views[i].world_from_cam.rotation.angularDistance(expect[i].rotation), 1e-9) << i;
  }
  // The robot moved between the two images: the poses differ.
  EXPECT_GT((s.views[0].world_from_cam.translation - s.views[1].world_from_cam.translation).norm(), 1e-3);
}

// ---- Whole imports of bags written here ----

Eigen::Quaterniond Rz(double a) { return Eigen::Quaterniond(Eigen::AngleAxisd(a, Eigen::Vector3d::UnitZ())); }

// odom -> base_link moves on a closed form: translation (0.4 t, -0.1 t, 0.02)
// m and yaw 0.3 t rad, sampled every 0.1 s over [0, 1] s; lerp and slerp are
// exact on it, so the interpolated pose must equal the closed form.
Pose BaseAt(double t) {
  Pose p;
  p.translation = Eigen::Vector3d(0.4 * t, -0.1 * t, 0.02);
  p.rotation = Rz(0.3 * t);
  return p;
}
Pose CamInBase() {
  Pose p;
  p.translation = Eigen::Vector3d(0.2, 0.05, 0.5);
  p.rotation = Eigen::Quaterniond(-0.5, 0.5, -0.5, 0.5);  // x forward -> z forward (REP 103 optical)
  return p;
}

constexpr int64_t kT0 = 1700000000000000000;  // a stamp in 2023, ns

struct SyntheticBag {
  std::vector<std::pair<std::string, std::string>> topics = {{"/tf", kRosTfMessageType},
                                                             {"/tf_static", kRosTfMessageType},
                                                             {"/cam/color/image_raw", kRosImageType},
                                                             {"/cam/color/camera_info", kRosCameraInfoType},
                                                             {"/cam/depth/image_rect", kRosImageType}};
  std::vector<BagMessage> messages;
  std::vector<double> image_times = {0.05, 0.37, 0.5, 0.99};
  std::vector<std::string> encodings = {"rgb8", "bgr8", "mono8", "rgb8"};
  std::string depth_encoding = "16UC1";

  void Build() {
    messages.push_back(
        {"/tf_static", kT0,
         EncodeTf({{kT0, "base_link", "cam_optical_frame", CamInBase().translation, CamInBase().rotation}})});
    for (int k = 0; k <= 10; ++k) {
      const double t = 0.1 * k;
      const int64_t ns = kT0 + static_cast<int64_t>(k) * 100000000;
      const Pose b = BaseAt(t);
      messages.push_back({"/tf", ns, EncodeTf({{ns, "odom", "base_link", b.translation, b.rotation}})});
    }
    for (size_t i = 0; i < image_times.size(); ++i) {
      const int64_t ns = kT0 + static_cast<int64_t>(std::llround(image_times[i] * 1e9));
      const std::string& e = encodings[i];
      const uint32_t step = (e == "mono8" ? kW : 3 * kW) + 4;  // padded rows
      messages.push_back(
          {"/cam/color/camera_info", ns, EncodeCameraInfo(ns, "cam_optical_frame", kW, kH, Intrinsics{})});
      messages.push_back(
          {"/cam/color/image_raw", ns,
           EncodeImage(ns, "cam_optical_frame", kW, kH, e, step, ColourData(static_cast<int>(i), e, step),
                       /*little_endian=*/i % 2 == 0)});
      std::vector<uint8_t> depth;
      const bool f32 = depth_encoding == "32FC1";
      for (int y = 0; y < kH; ++y) {
        for (int x = 0; x < kW; ++x) {
          const double mm = 500 + 10 * x + 100 * y + static_cast<double>(i);
          if (f32) {
            float m = x == 0 && y == 0 ? std::nanf("") : static_cast<float>(mm / 1000.0);
            uint8_t b[4];
            std::memcpy(b, &m, 4);
            depth.insert(depth.end(), b, b + 4);
          } else {
            const uint16_t v = static_cast<uint16_t>(mm);
            depth.push_back(static_cast<uint8_t>(v & 0xff));
            depth.push_back(static_cast<uint8_t>(v >> 8));
          }
        }
      }
      messages.push_back(
          {"/cam/depth/image_rect", ns + 2000000,  // 2 ms after the colour image
           EncodeImage(ns + 2000000, "cam_optical_frame", kW, kH, depth_encoding, kW * (f32 ? 4 : 2), depth)});
    }
  }
};

Ros2ImportOptions Options(const fs::path& bag, const fs::path& out) {
  Ros2ImportOptions o;
  o.bag_dir = bag;
  o.output_dir = out;
  o.image_topic = "/cam/color/image_raw";
  o.depth_topic = "/cam/depth/image_rect";
  return o;
}

// ROS's equidistant model is OpenCV's cv::fisheye (D = k1..k4): the
// session's camera projects as cv::fisheye::projectPoints does with K and D.
TEST(Ros2Import, EquidistantCalibrationsBecomeOpenCvFisheyeCameras) {
  TempDir temp;
  SyntheticBag b;
  b.Build();
  Intrinsics fisheye;
  fisheye.model = "equidistant";
  fisheye.d = {0.02, -0.004, 0.0007, -0.0001};
  for (BagMessage& m : b.messages) {
    if (m.topic == "/cam/color/camera_info") {
      m.data = EncodeCameraInfo(m.timestamp_ns, "cam_optical_frame", kW, kH, fisheye);
    }
  }
  WriteBag(temp.path() / "bag", b.topics, b.messages);
  const Ros2ImportOptions o = Options(temp.path() / "bag", temp.path() / "session");
  ImportRos2Bag(o);
  const Session s = LoadSession(o.output_dir);
  ASSERT_EQ(s.cameras.size(), 1u);
  const Camera& c = s.cameras[0];
  EXPECT_EQ(c.model, CameraModelType::kOpenCVFisheye);
  const std::vector<cv::Point3d> object = {{0.3, -0.2, 1.0}, {-0.9, 0.4, 0.7}, {0.01, 0.02, 2.0}};
  std::vector<cv::Point2d> expect;
  const cv::Matx33d k(fisheye.fx, 0, fisheye.cx, 0, fisheye.fy, fisheye.cy, 0, 0, 1);
  const cv::Vec4d d(fisheye.d[0], fisheye.d[1], fisheye.d[2], fisheye.d[3]);
  cv::fisheye::projectPoints(object, expect, cv::Vec3d(0, 0, 0), cv::Vec3d(0, 0, 0), k, d);
  for (size_t i = 0; i < object.size(); ++i) {
    const auto px = ProjectCamPoint(c, Eigen::Vector3d(object[i].x, object[i].y, object[i].z));
    ASSERT_TRUE(px.has_value());
    EXPECT_NEAR(px->x(), expect[i].x, 1e-9);
    EXPECT_NEAR(px->y(), expect[i].y, 1e-9);
  }
}

TEST(Ros2Import, PosesFromTheTfChainMatchTheClosedFormAndImagesRoundTrip) {
  for (const std::string depth_encoding : {"16UC1", "32FC1"}) {
    TempDir temp;
    SyntheticBag b;
    b.depth_encoding = depth_encoding;
    b.Build();
    WriteBag(temp.path() / "bag", b.topics, b.messages);
    const Ros2ImportOptions o = Options(temp.path() / "bag", temp.path() / "session");
    const Ros2ImportSummary summary = ImportRos2Bag(o);
    EXPECT_EQ(summary.num_views, 4);
    EXPECT_EQ(summary.num_with_depth, 4);
    EXPECT_EQ(summary.camera_info_topic, "/cam/color/camera_info");  // the image topic's sibling
    EXPECT_EQ(summary.world_frame, "odom");                          // the tree's root
    EXPECT_EQ(summary.camera_frame, "cam_optical_frame");
    const Session s = LoadSession(o.output_dir);
    ASSERT_EQ(s.cameras.size(), 1u);
    EXPECT_EQ(s.cameras[0].model, CameraModelType::kOpenCV);
    EXPECT_EQ(s.cameras[0].fx, 500);
    EXPECT_EQ(s.cameras[0].cy, 23.25);
    EXPECT_EQ(s.cameras[0].distortion[4], 0.01);
    ASSERT_EQ(s.views.size(), 4u);
    for (size_t i = 0; i < s.views.size(); ++i) {
      const View& v = s.views[i];
      const Pose expect = BaseAt(b.image_times[i]) * CamInBase();
      EXPECT_LT((v.world_from_cam.translation - expect.translation).norm(), 1e-9) << i;
      EXPECT_LT(v.world_from_cam.rotation.angularDistance(expect.rotation), 1e-9) << i;
      EXPECT_NEAR(v.timestamp_s, 1.7e9 + b.image_times[i], 1e-6);
      const cv::Mat img = cv::imread((o.output_dir / v.image).string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(img.cols, kW);
      ASSERT_EQ(img.rows, kH);
      for (int y = 0; y < kH; ++y) {
        for (int x = 0; x < kW; ++x) {
          if (b.encodings[i] == "mono8") {
            ASSERT_EQ(img.at<uint8_t>(y, x), Pixel(static_cast<int>(i), x, y, 0));
          } else {
            const cv::Vec3b p = img.at<cv::Vec3b>(y, x);  // OpenCV's BGR
            ASSERT_EQ(p[2], Pixel(static_cast<int>(i), x, y, 0));
            ASSERT_EQ(p[1], Pixel(static_cast<int>(i), x, y, 1));
            ASSERT_EQ(p[0], Pixel(static_cast<int>(i), x, y, 2));
          }
        }
      }
      ASSERT_TRUE(v.depth);
      const cv::Mat depth = cv::imread((o.output_dir / *v.depth).string(), cv::IMREAD_UNCHANGED);
      ASSERT_EQ(depth.type(), CV_16UC1);
      for (int y = 0; y < kH; ++y) {
        for (int x = 0; x < kW; ++x) {
          const int expect_mm =
              depth_encoding == "32FC1" && x == 0 && y == 0 ? 0 : 500 + 10 * x + 100 * y + static_cast<int>(i);
          ASSERT_EQ(depth.at<uint16_t>(y, x), expect_mm) << depth_encoding << " " << x << "," << y;
        }
      }
    }
    const ValidationReport report = ValidateSession(o.output_dir, ValidateOptions{1, true, false});
    EXPECT_TRUE(report.valid()) << report.Summary();
  }
}

TEST(Ros2Import, SameBagGivesByteIdenticalSessions) {
  TempDir temp;
  SyntheticBag b;
  b.Build();
  WriteBag(temp.path() / "bag", b.topics, b.messages);
  Ros2ImportOptions o = Options(temp.path() / "bag", temp.path() / "a");
  o.session_id = "row12";
  ImportRos2Bag(o);
  o.output_dir = temp.path() / "b";
  ImportRos2Bag(o);
  size_t files = 0;
  for (const auto& entry : fs::recursive_directory_iterator(temp.path() / "a")) {
    if (!entry.is_regular_file()) continue;
    const fs::path rel = fs::relative(entry.path(), temp.path() / "a");
    EXPECT_EQ(ReadFileBytes(entry.path()), ReadFileBytes(temp.path() / "b" / rel)) << rel;
    ++files;
  }
  EXPECT_EQ(files, 1u + 4u + 4u);  // session.json, images, depth maps
}

TEST(Ros2Import, NamedWorldFrameAndDepthToleranceAreHonoured) {
  TempDir temp;
  SyntheticBag b;
  b.Build();
  const Eigen::Vector3d map_t(10, 20, 0);
  b.messages.push_back({"/tf_static", kT0, EncodeTf({{kT0, "map", "odom", map_t, Rz(0.5)}})});
  WriteBag(temp.path() / "bag", b.topics, b.messages);
  Ros2ImportOptions o = Options(temp.path() / "bag", temp.path() / "s1");
  o.world_frame = "odom";
  o.depth_max_offset_ms = 1.0;  // the depth images are 2 ms late
  const Ros2ImportSummary summary = ImportRos2Bag(o);
  EXPECT_EQ(summary.num_with_depth, 0);
  ASSERT_FALSE(summary.warnings.empty());
  const Session s1 = LoadSession(o.output_dir);
  o.world_frame = "";  // the root is now map
  o.output_dir = temp.path() / "s2";
  EXPECT_EQ(ImportRos2Bag(o).world_frame, "map");
  const Session s2 = LoadSession(o.output_dir);
  for (size_t i = 0; i < s1.views.size(); ++i) {
    const Eigen::Vector3d expect = map_t + Rz(0.5) * s1.views[i].world_from_cam.translation;
    EXPECT_LT((s2.views[i].world_from_cam.translation - expect).norm(), 1e-9);
  }
}

TEST(Ros2Import, SkipUnposedLeavesOutImagesOutsideTheTfSamplesAndListsThem) {
  TempDir temp;
  SyntheticBag b;
  b.image_times = {-0.2, 0.37, 0.5, 1.3};  // the first and last lie outside [0, 1] s
  b.encodings = {"rgb8", "rgb8", "rgb8", "rgb8"};
  b.Build();
  WriteBag(temp.path() / "bag", b.topics, b.messages);
  Ros2ImportOptions o = Options(temp.path() / "bag", temp.path() / "session");
  EXPECT_THROW(ImportRos2Bag(o), InputError);  // strict by default
  EXPECT_FALSE(fs::exists(o.output_dir));
  o.skip_unposed = true;
  const Ros2ImportSummary summary = ImportRos2Bag(o);
  EXPECT_EQ(summary.num_views, 2);
  ASSERT_EQ(summary.skipped.size(), 2u);
  const Session s = LoadSession(o.output_dir);
  ASSERT_EQ(s.views.size(), 2u);
  for (size_t i = 0; i < 2; ++i) {
    const Pose expect = BaseAt(b.image_times[i + 1]) * CamInBase();
    EXPECT_LT((s.views[i].world_from_cam.translation - expect.translation).norm(), 1e-9);
    // The images are those of messages 1 and 2.
    const cv::Mat img = cv::imread((o.output_dir / s.views[i].image).string(), cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(img.empty());
    EXPECT_EQ(img.at<cv::Vec3b>(0, 0)[2], Pixel(static_cast<int>(i + 1), 0, 0, 0));
  }
  const Json rejects = ReadJsonFile(o.output_dir / kRos2ImportRejectsFileName);
  RequireJsonSchema(rejects, "ros2_import_rejects.schema.json", "rejects");
  ASSERT_EQ(rejects["images"].size(), 2u);
  EXPECT_EQ(rejects["images"][0]["message_index"], 0);
  EXPECT_EQ(rejects["images"][1]["message_index"], 3);
  EXPECT_NE(rejects["images"][1]["message"].get<std::string>().find("after the last"), std::string::npos);
  const ValidationReport report = ValidateSession(o.output_dir, ValidateOptions{1, true, false});
  EXPECT_TRUE(report.valid()) << report.Summary();
}

TEST(Ros2Import, BadBagsAreClearErrorsAndWriteNothing) {
  struct Case {
    std::string name;
    std::function<void(SyntheticBag*)> before;  // on the settings, before Build
    std::function<void(SyntheticBag*)> after;   // on the messages
    std::vector<std::string> expect;
  };
  const auto edit = [](const std::string& topic, int64_t stamp, std::function<void(BagMessage*)> fn) {
    return [=](SyntheticBag* b) {
      for (BagMessage& m : b->messages) {
        if (m.topic == topic && m.timestamp_ns == stamp) fn(&m);
      }
    };
  };
  const std::vector<Case> cases = {
      {"image before the first transform",
       [](SyntheticBag* b) { b->image_times[0] = -0.2; },
       nullptr,
       {"topic /cam/color/image_raw message 0", "field header.stamp", "odom -> base_link has no sample around",
        "before the first"}},
      {"unknown encoding",
       [](SyntheticBag* b) { b->encodings[1] = "yuv422"; },
       nullptr,
       {"topic /cam/color/image_raw message 1", "field encoding", "'yuv422' is not read"}},
      {"truncated image message",
       nullptr,
       edit("/cam/color/image_raw", kT0 + 500000000, [](BagMessage* m) { m->data.resize(m->data.size() - 7); }),
       {"topic /cam/color/image_raw message 2", "field data", "truncated"}},
      {"truncated tf message",
       nullptr,
       edit("/tf", kT0 + 300000000, [](BagMessage* m) { m->data.resize(90); }),
       {"topic /tf message 3", "field transforms[0].transform.rotation.", "truncated"}},
      {"camera frame not in the tf tree",
       nullptr,
       [](SyntheticBag* b) { std::erase_if(b->messages, [](const BagMessage& m) { return m.topic == "/tf_static"; }); },
       {"camera frame 'cam_optical_frame' is not in the tf tree"}},
      {"fisheye calibration with five coefficients",
       nullptr,
       [](SyntheticBag* b) {
         Intrinsics fisheye;
         fisheye.model = "equidistant";
         fisheye.d = {0.1, 0.01, 0, 0, 0};
         for (BagMessage& m : b->messages) {
           if (m.topic == "/cam/color/camera_info") {
             m.data = EncodeCameraInfo(m.timestamp_ns, "cam_optical_frame", kW, kH, fisheye);
           }
         }
       },
       {"topic /cam/color/camera_info message 0", "field d", "equidistant has 4 coefficients, D has 5"}},
      {"unknown distortion model",
       nullptr,
       [](SyntheticBag* b) {
         Intrinsics other;
         other.model = "double_sphere";
         for (BagMessage& m : b->messages) {
           if (m.topic == "/cam/color/camera_info") {
             m.data = EncodeCameraInfo(m.timestamp_ns, "cam_optical_frame", kW, kH, other);
           }
         }
       },
       {"topic /cam/color/camera_info message 0", "field distortion_model", "'double_sphere' is not read"}},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    TempDir temp;
    SyntheticBag b;
    if (c.before) c.before(&b);
    b.Build();
    if (c.after) c.after(&b);
    WriteBag(temp.path() / "bag", b.topics, b.messages);
    const Ros2ImportOptions o = Options(temp.path() / "bag", temp.path() / "session");
    const std::string e = ErrorText([&] { ImportRos2Bag(o); });
    for (const std::string& s : c.expect) EXPECT_NE(e.find(s), std::string::npos) << "want '" << s << "' in: " << e;
    EXPECT_NE(e.find("bag"), std::string::npos) << e;
    EXPECT_FALSE(fs::exists(o.output_dir));
  }
}

}  // namespace
}  // namespace seereach
