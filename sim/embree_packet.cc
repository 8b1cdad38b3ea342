#include "sim/embree_packet.h"

#include <fmt/format.h>

#include "core/error.h"

namespace seereach::sim {

void RequirePacketAlignment(const void* p, size_t alignment_bytes, const char* what) {
  const auto address = reinterpret_cast<uintptr_t>(p);
  SEEREACH_CHECK(address % alignment_bytes == 0,
                 fmt::format("{} at {:#x} is not {}-byte aligned, as Embree's packet queries require", what, address,
                             alignment_bytes));
}

static_assert(alignof(PacketMask<4>) == 16 && alignof(PacketMask<8>) == 32 && alignof(PacketMask<16>) == 64);
static_assert(alignof(RTCRayHit4) >= 16 && alignof(RTCRayHit8) >= 32 && alignof(RTCRayHit16) >= 64);

}  // namespace seereach::sim
