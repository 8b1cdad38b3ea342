// No heap allocation after load: this binary replaces the global operator
// new (every form) and glibc's malloc family (which Eigen's aligned_malloc
// calls directly) with counting versions, and checks that repeated Run()
// calls of both branches allocate nothing.

#include <atomic>
#include <cstdlib>
#include <new>

#include <gtest/gtest.h>

#include "policy/quantize.h"
#include "policy/runtime.h"
#include "policy/two_rate.h"
#include "tests/policy/reference_model.h"
#include "tests/support/temp_dir.h"

extern "C" {
void* __libc_malloc(size_t);
void* __libc_calloc(size_t, size_t);
void* __libc_realloc(void*, size_t);
void* __libc_memalign(size_t, size_t);
void __libc_free(void*);
}

namespace {
std::atomic<long> g_allocations{0};
}

extern "C" {
void* malloc(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
void* calloc(size_t n, size_t s) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(n, s);
}
void* realloc(void* p, size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
void* memalign(size_t a, size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(a, n);
}
void* aligned_alloc(size_t a, size_t n) { return memalign(a, n); }
int posix_memalign(void** out, size_t a, size_t n) {
  *out = memalign(a, n);
  return *out ? 0 : ENOMEM;
}
void free(void* p) { __libc_free(p); }
}

void* operator new(size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n) { return operator new(n); }
void* operator new(size_t n, std::align_val_t a) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = __libc_memalign(static_cast<size_t>(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](size_t n, std::align_val_t a) { return operator new(n, a); }
void* operator new(size_t n, const std::nothrow_t&) noexcept {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n ? n : 1);
}
void* operator new[](size_t n, const std::nothrow_t& t) noexcept { return operator new(n, t); }
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, size_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, size_t, std::align_val_t) noexcept { __libc_free(p); }

namespace seereach::policy {
namespace {

TEST(NoAlloc, TheCounterSeesOperatorNewAndMalloc) {
  const long before = g_allocations.load();
  auto* v = new std::vector<int>(100);
  void* m = std::malloc(10);
  delete v;
  std::free(m);
  EXPECT_GE(g_allocations.load() - before, 3);
}

class NoAllocPerWidth : public ::testing::TestWithParam<double> {};

TEST_P(NoAllocPerWidth, RunAllocatesNothingOnEitherBranch) {
  const ModelConfig config = test::SmallConfig(Variant::kFull, GetParam(), 96, 96);
  test_support::TempDir dir("policy-noalloc");
  WriteModelFile(dir.path() / "m.srm", config, test::RandomTensors(config, 2));
  auto model = PolicyModel::Load(dir.path() / "m.srm");
  SlowBranch slow(model);
  FastBranch fast(model);
  const auto in = test::MakeInputs(config, 4);
  // Warm-up call: lazily initialised statics (Eigen's cache sizes) may run here.
  ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
  ASSERT_EQ(fast.Run(slow.features(), slow.g(), in.proprio.data()), RunStatus::kOk);
  const long before = g_allocations.load();
  for (int i = 0; i < 5; ++i) {
    ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    for (int j = 0; j < 10; ++j) ASSERT_EQ(fast.Run(slow.features(), slow.g(), in.proprio.data()), RunStatus::kOk);
  }
  const long slow_and_fast = g_allocations.load() - before;
  EXPECT_EQ(slow_and_fast, 0);
}

// The int8 kernels (quantized convolutions, token projection, linears and
// the int8 k of the fast part) on their preallocated scratch.
TEST_P(NoAllocPerWidth, Int8RunAllocatesNothingOnEitherBranch) {
  const ModelConfig config = test::SmallConfig(Variant::kFull, GetParam(), 96, 96);
  test_support::TempDir dir("policy-noalloc-int8");
  const auto fp32 = test::RandomTensors(config, 2);
  WriteModelFile(dir.path() / "m.srm", config, fp32);
  const auto in = test::MakeInputs(config, 4);
  const ActivationRanges ranges =
      CalibrateRanges(PolicyModel::Load(dir.path() / "m.srm"), 1, [&](int, CalibrationSample* s) {
        s->rgbd = in.rgbd;
        s->instruction = in.instruction;
        s->proprio = in.proprio;
      });
  auto fp32_model = PolicyModel::Load(dir.path() / "m.srm");
  WriteModelFile(dir.path() / "q.srm", config, QuantizeTensors(config, fp32, *fp32_model, ranges),
                 R"({"scheme": "test"})");
  auto model = PolicyModel::Load(dir.path() / "q.srm");
  ASSERT_TRUE(model->quantized());
  SlowBranch slow(model);
  FastBranch fast(model);
  ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
  ASSERT_EQ(fast.Run(slow.features(), slow.g(), in.proprio.data()), RunStatus::kOk);
  const long before = g_allocations.load();
  for (int i = 0; i < 5; ++i) {
    ASSERT_EQ(slow.Run(in.rgbd.data(), in.instruction.data(), in.proprio.data()), RunStatus::kOk);
    for (int j = 0; j < 10; ++j) ASSERT_EQ(fast.Run(slow.features(), slow.g(), in.proprio.data()), RunStatus::kOk);
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
}

TEST(NoAlloc, HandoffAndWatchdogAllocateNothing) {
  const ModelConfig config = test::SmallConfig(Variant::kFull, 1.0, 96, 96);
  test_support::TempDir dir("policy-noalloc-2rate");
  WriteModelFile(dir.path() / "m.srm", config, test::RandomTensors(config, 2));
  auto model = PolicyModel::Load(dir.path() / "m.srm");
  SlowBranch slow(model);
  LatestFeatures latest(config.tokens() * config.feature_dim(), config.feature_dim());
  FastController controller(model, {1.0, 2.0});
  const auto in = test::MakeInputs(config, 4);
  ASSERT_EQ(RunSlowAndPublish(slow, in.rgbd.data(), in.instruction.data(), in.proprio.data(), 0.0, latest),
            RunStatus::kOk);
  controller.Tick(latest.Latest(), 0.0, in.proprio.data());
  const long before = g_allocations.load();
  for (int i = 0; i < 30; ++i) {
    if (i % 10 == 0) {
      ASSERT_EQ(RunSlowAndPublish(slow, in.rgbd.data(), in.instruction.data(), in.proprio.data(), i * 0.1, latest),
                RunStatus::kOk);
    }
    // Fresh, stale and paused ticks alike.
    controller.Tick(latest.Latest(), i * 0.1 + (i % 3) * 1.2, in.proprio.data());
  }
  EXPECT_EQ(g_allocations.load() - before, 0);
}

INSTANTIATE_TEST_SUITE_P(Widths, NoAllocPerWidth, ::testing::Values(0.25, 1.0, 4.0));

}  // namespace
}  // namespace seereach::policy
