// ROS 2 bags: the first byte picks what the rest is — a sensor_msgs/Image,
// sensor_msgs/CameraInfo or tf2_msgs/TFMessage CDR message, a metadata.yaml,
// or a .db3 file read as a bag (every message of every topic decoded by its
// type).
#include "core/error.h"
#include "fuzz/fuzz_support.h"
#include "io/ros2_bag.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  using namespace seereach;
  if (size == 0) return 0;
  const std::span<const uint8_t> message(data + 1, size - 1);
  const std::string_view bytes(reinterpret_cast<const char*>(data) + 1, size - 1);
  try {
    switch (data[0] % 5) {
      case 0: DecodeRosImage(message); break;
      case 1: DecodeRosCameraInfo(message); break;
      case 2: DecodeRosTfMessage(message); break;
      case 3: ParseRos2Metadata(std::string(bytes), "metadata.yaml"); break;
      default: {
        fuzz::WriteScratch("metadata.yaml",
                           "rosbag2_bagfile_information:\n  version: 5\n  storage_identifier: sqlite3\n"
                           "  relative_file_paths: [bag_0.db3]\n");
        fuzz::WriteScratch("bag_0.db3", bytes);
        const Ros2Bag bag = OpenRos2Bag(fuzz::ScratchDir());
        for (const Ros2Topic& topic : bag.topics) {
          ForEachRos2Message(bag, topic.name, [&](const Ros2Message& m) {
            try {
              if (topic.type == kRosImageType) DecodeRosImage(m.data);
              if (topic.type == kRosCameraInfoType) DecodeRosCameraInfo(m.data);
              if (topic.type == kRosTfMessageType) DecodeRosTfMessage(m.data);
            } catch (const CdrError&) {
            }
          });
        }
        break;
      }
    }
  } catch (const InputError&) {
  } catch (const CdrError&) {
  }
  return 0;
}
