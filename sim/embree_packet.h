#pragma once

// Embree's packet queries with their alignment contract made explicit.
//
// rtcIntersect4/8/16 (and rtcOccluded4/8/16) read the valid mask and the ray
// packet with aligned vector loads: 16, 32 and 64 bytes for packets of 4, 8
// and 16 (Embree 3 manual, rtcIntersect4). Embree's RTCRayHitN types carry that
// alignment; a plain `int valid[N]` does not, and works only while the stack
// happens to line up (under AddressSanitizer it did not: a SEGV inside
// rtcIntersect16). PacketMask<N> carries the alignment in its type, and
// Intersect checks both pointers on every call, in every build: one mask
// test per packet, invisible next to the traversal.

#include <cstddef>
#include <cstdint>

#include <embree3/rtcore.h>

namespace seereach::sim {

// Embree's required alignment, in bytes, of an N-wide mask and packet.
constexpr size_t PacketAlignmentBytes(int n) { return 4 * static_cast<size_t>(n); }

template <int N>
struct alignas(PacketAlignmentBytes(N)) PacketMask {
  int lane[N];  // -1: active, 0: inactive (Embree's convention)
};

// Aborts with an internal-check failure naming `what` unless `p` is aligned to
// `alignment_bytes`.
void RequirePacketAlignment(const void* p, size_t alignment_bytes, const char* what);

template <int N>
struct Packet;

template <>
struct Packet<4> {
  using RayHit = RTCRayHit4;
  static void Intersect(const PacketMask<4>& valid, RTCScene scene, RTCIntersectContext* ctx, RayHit* rh) {
    RequirePacketAlignment(valid.lane, PacketAlignmentBytes(4), "rtcIntersect4 valid mask");
    RequirePacketAlignment(rh, PacketAlignmentBytes(4), "rtcIntersect4 ray packet");
    rtcIntersect4(valid.lane, scene, ctx, rh);
  }
};

template <>
struct Packet<8> {
  using RayHit = RTCRayHit8;
  static void Intersect(const PacketMask<8>& valid, RTCScene scene, RTCIntersectContext* ctx, RayHit* rh) {
    RequirePacketAlignment(valid.lane, PacketAlignmentBytes(8), "rtcIntersect8 valid mask");
    RequirePacketAlignment(rh, PacketAlignmentBytes(8), "rtcIntersect8 ray packet");
    rtcIntersect8(valid.lane, scene, ctx, rh);
  }
};

template <>
struct Packet<16> {
  using RayHit = RTCRayHit16;
  static void Intersect(const PacketMask<16>& valid, RTCScene scene, RTCIntersectContext* ctx, RayHit* rh) {
    RequirePacketAlignment(valid.lane, PacketAlignmentBytes(16), "rtcIntersect16 valid mask");
    RequirePacketAlignment(rh, PacketAlignmentBytes(16), "rtcIntersect16 ray packet");
    rtcIntersect16(valid.lane, scene, ctx, rh);
  }
};

}  // namespace seereach::sim
