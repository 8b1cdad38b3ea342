#include "sim/embree_packet.h"

#include <cstdint>
#include <memory>
#include <vector>

#include <gtest/gtest.h>

namespace seereach::sim {
namespace {

bool AlignedTo(const void* p, size_t bytes) { return reinterpret_cast<uintptr_t>(p) % bytes == 0; }

TEST(EmbreePacket, MasksCarryEmbreesAlignmentOnTheStackInStructsAndInContainers) {
  PacketMask<4> m4;
  PacketMask<8> m8;
  PacketMask<16> m16;
  EXPECT_TRUE(AlignedTo(m4.lane, 16));
  EXPECT_TRUE(AlignedTo(m8.lane, 32));
  EXPECT_TRUE(AlignedTo(m16.lane, 64));

  struct Holder {
    char pad;
    PacketMask<16> mask;
    RTCRayHit16 rays;
  };
  auto holder = std::make_unique<Holder>();
  EXPECT_TRUE(AlignedTo(holder->mask.lane, 64));
  EXPECT_TRUE(AlignedTo(&holder->rays, 64));

  std::vector<PacketMask<16>> masks(7);
  for (const auto& m : masks) EXPECT_TRUE(AlignedTo(m.lane, 64));
}

TEST(EmbreePacket, AlignedPointersPassTheCheck) {
  alignas(64) unsigned char buffer[128] = {};
  RequirePacketAlignment(buffer, 64, "test buffer");
  RequirePacketAlignment(buffer + 16, 16, "test buffer");
  RequirePacketAlignment(buffer + 32, 32, "test buffer");
}

TEST(EmbreePacketDeathTest, AMisalignedMaskOrPacketAbortsNamingIt) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  alignas(64) unsigned char buffer[128] = {};
  // 16-byte aligned but not 64: what a plain int[16] on the stack may be.
  EXPECT_DEATH(RequirePacketAlignment(buffer + 16, 64, "rtcIntersect16 valid mask"),
               "rtcIntersect16 valid mask at 0x[0-9a-f]+ is not 64-byte aligned");
  EXPECT_DEATH(RequirePacketAlignment(buffer + 4, 16, "rtcIntersect4 ray packet"),
               "rtcIntersect4 ray packet .* is not 16-byte aligned");
}

}  // namespace
}  // namespace seereach::sim
