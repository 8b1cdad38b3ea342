#include "policy/runtime.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstring>

#include <Eigen/Core>
#if defined(__SSE2__)
#include <emmintrin.h>
#endif
#if defined(__x86_64__)
#include <immintrin.h>
#endif

namespace seereach::policy {
namespace {

using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using ColMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::ColMajor>;
using Vec = Eigen::Matrix<float, Eigen::Dynamic, 1>;

// Output pixels per im2col tile in the int8 convolutions.
constexpr int kConvTile = 64;
// GEMM tiles: Eigen packs blocks of the operands into buffers it takes from
// the stack below 128 KiB and from the heap above; tiles of at most 64 x 128
// (A) and 128 x 64 (B) floats keep every product on the stack path, so
// Run() never allocates whatever the width.
constexpr int kGemmM = 64, kGemmK = 128, kGemmN = 64;

// c = a * b, tile by tile.
template <typename C, typename A, typename B>
void TiledGemm(C& c, const A& a, const B& b) {
  const Eigen::Index m = a.rows(), k = a.cols(), n = b.cols();
  c.setZero();
  for (Eigen::Index i = 0; i < m; i += kGemmM) {
    const Eigen::Index mi = std::min<Eigen::Index>(kGemmM, m - i);
    for (Eigen::Index j = 0; j < n; j += kGemmN) {
      const Eigen::Index nj = std::min<Eigen::Index>(kGemmN, n - j);
      for (Eigen::Index kk = 0; kk < k; kk += kGemmK) {
        const Eigen::Index kj = std::min<Eigen::Index>(kGemmK, k - kk);
        c.block(i, j, mi, nj).noalias() += a.block(i, kk, mi, kj) * b.block(kk, j, kj, nj);
      }
    }
  }
}

const float* F32(const ModelFile& file, const std::string& name) { return file.tensor(name).f32(); }

// ---- fp32 GEMM with AVX2 + FMA or AVX-512, chosen at run time ---------------
// The build targets baseline x86-64 (SSE2, no -march), where Eigen's
// kernels cannot use AVX2; the convolutions and the token projection are
// most of the slow branch, so on a CPU that has AVX2 and FMA (or AVX-512)
// they go through these kernels (functions compiled for that target, called
// only after the CPU check), elsewhere through Eigen.
std::atomic<int> g_kernel_limit{static_cast<int>(KernelIsa::kAvx512)};

#if defined(__x86_64__)
KernelIsa CpuIsa() {
  static const KernelIsa isa = __builtin_cpu_supports("avx512f")                                 ? KernelIsa::kAvx512
                               : __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma") ? KernelIsa::kAvx2
                                                                                                 : KernelIsa::kPortable;
  return isa;
}
bool CpuHasVnni() {
  static const bool has = __builtin_cpu_supports("avx512f") && __builtin_cpu_supports("avx512vnni");
  return has;
}
#else
KernelIsa CpuIsa() { return KernelIsa::kPortable; }
bool CpuHasVnni() { return false; }
#endif

KernelIsa Active() {
  return static_cast<KernelIsa>(std::min(static_cast<int>(CpuIsa()), g_kernel_limit.load(std::memory_order_relaxed)));
}
bool VectorKernels() { return Active() >= KernelIsa::kAvx2; }

#if defined(__x86_64__)

// c[r * ldc + j] = sum_kk a[r * k + kk] * b_rows[kk][j] for r < rows, j < n.
// B comes as one pointer per row so the convolutions can hand it runs of
// their input planes without copying them. Blocks of 6 rows x 16 columns
// (12 accumulators: 12 FMAs per 2 loads of B and 6 broadcasts of A, so the
// FMA units rather than the load ports set the pace), over slices of
// kGemmAvx2K rows of B, each 16-column panel of a slice (16 KiB) staying in
// L1 while the rows of a kGemmAvx2M-row block of A (96 KiB, in L2) pass
// over it; without that block, wide layers' weights (megabytes) would
// stream from L3 once per panel. Each output is one FMA chain in k order
// whatever the blocking: a slice's partial sums go through memory
// unchanged.
constexpr int kGemmAvx2K = 256, kGemmAvx2M = 96;

// The blocking every vector GEMM here shares: slices of kGemmAvx2K k-steps
// of B, blocks of kGemmAvx2M rows of A, panels of Kernel::kColumns columns,
// and in a block 6 rows at a time, then the 1..5 left.
// Kernel::Rows<R>(a, lda, kc, b_rows, j, n, c, ldc, accumulate) computes
// one panel of R rows for one slice; A holds a_per_k values per k-step
// (1 float, or 4 bytes for the VNNI kernel).
template <class Kernel, class A, class B, class C>
void BlockedGemm(const A* a, int rows, int k, int a_per_k, const B* const* b_rows, int n, C* c, size_t ldc) {
  const size_t lda = static_cast<size_t>(k) * a_per_k;
  for (int k0 = 0; k0 < k; k0 += kGemmAvx2K) {
    const int kc = std::min(kGemmAvx2K, k - k0);
    const bool accumulate = k0 > 0;
    auto at = [&](int r) { return a + r * lda + static_cast<size_t>(k0) * a_per_k; };
    for (int r0 = 0; r0 < rows; r0 += kGemmAvx2M) {
      const int r1 = std::min(rows, r0 + kGemmAvx2M);
      for (int j = 0; j < n; j += Kernel::kColumns) {
        int r = r0;
        for (; r + 6 <= r1; r += 6)
          Kernel::template Rows<6>(at(r), lda, kc, b_rows + k0, j, n, c + r * ldc, ldc, accumulate);
        switch (r1 - r) {
          case 5: Kernel::template Rows<5>(at(r), lda, kc, b_rows + k0, j, n, c + r * ldc, ldc, accumulate); break;
          case 4: Kernel::template Rows<4>(at(r), lda, kc, b_rows + k0, j, n, c + r * ldc, ldc, accumulate); break;
          case 3: Kernel::template Rows<3>(at(r), lda, kc, b_rows + k0, j, n, c + r * ldc, ldc, accumulate); break;
          case 2: Kernel::template Rows<2>(at(r), lda, kc, b_rows + k0, j, n, c + r * ldc, ldc, accumulate); break;
          case 1: Kernel::template Rows<1>(at(r), lda, kc, b_rows + k0, j, n, c + r * ldc, ldc, accumulate); break;
          default: break;
        }
      }
    }
  }
}

template <int R, int V, bool kMasked>
__attribute__((target("avx2,fma"))) inline void GemmAvx2Block(const float* a, int lda, int kc,
                                                              const float* const* b_rows, int j, __m256i mask, float* c,
                                                              size_t ldc, bool accumulate) {
  __m256 s[R][V];
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) {
      const float* cp = c + r * ldc + j + 8 * v;
      s[r][v] = !accumulate ? _mm256_setzero_ps() : kMasked ? _mm256_maskload_ps(cp, mask) : _mm256_loadu_ps(cp);
    }
  }
  for (int kk = 0; kk < kc; ++kk) {
    const float* bp = b_rows[kk] + j;
    __m256 bv[V];
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) bv[v] = kMasked ? _mm256_maskload_ps(bp + 8 * v, mask) : _mm256_loadu_ps(bp + 8 * v);
#pragma GCC unroll 6
    for (int r = 0; r < R; ++r) {
      const __m256 x = _mm256_broadcast_ss(a + r * lda + kk);
#pragma GCC unroll 2
      for (int v = 0; v < V; ++v) s[r][v] = _mm256_fmadd_ps(x, bv[v], s[r][v]);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) {
      float* cp = c + r * ldc + j + 8 * v;
      if (kMasked) {
        _mm256_maskstore_ps(cp, mask, s[r][v]);
      } else {
        _mm256_storeu_ps(cp, s[r][v]);
      }
    }
  }
}

// Columns [j, min(j + 16, n)) of one block of R rows, for one slice of B.
template <int R>
__attribute__((target("avx2,fma"))) void GemmAvx2Rows(const float* a, int lda, int kc, const float* const* b_rows,
                                                      int j, int n, float* c, size_t ldc, bool accumulate) {
  const __m256i zero = _mm256_setzero_si256();
  if (j + 16 <= n) {
    GemmAvx2Block<R, 2, false>(a, lda, kc, b_rows, j, zero, c, ldc, accumulate);
  } else if (j + 8 <= n) {
    GemmAvx2Block<R, 1, false>(a, lda, kc, b_rows, j, zero, c, ldc, accumulate);
    if (j + 8 < n) GemmAvx2Rows<R>(a, lda, kc, b_rows, j + 8, n, c, ldc, accumulate);
  } else {
    // The last 1..7 columns through masked loads and stores.
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    const __m256i mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(n - j), lane);
    GemmAvx2Block<R, 1, true>(a, lda, kc, b_rows, j, mask, c, ldc, accumulate);
  }
}

struct Avx2Kernel {
  static constexpr int kColumns = 16;
  template <int R>
  static void Rows(const float* a, size_t lda, int kc, const float* const* b_rows, int j, int n, float* c, size_t ldc,
                   bool accumulate) {
    GemmAvx2Rows<R>(a, static_cast<int>(lda), kc, b_rows, j, n, c, ldc, accumulate);
  }
};

void GemmAvx2(const float* a, int rows, int k, const float* const* b_rows, int n, float* c, size_t ldc) {
  BlockedGemm<Avx2Kernel>(a, rows, k, 1, b_rows, n, c, ldc);
}

// GemmAvx2 with 512-bit registers: blocks of 6 rows x 32 columns (12
// accumulators of 16 lanes), the same slices and row blocks, AVX-512's own
// masks for the last columns; each output the same FMA chain as there.
template <int R, int V>
__attribute__((target("avx512f"))) inline void GemmAvx512Block(const float* a, int lda, int kc,
                                                               const float* const* b_rows, int j, __mmask16 last,
                                                               float* c, size_t ldc, bool accumulate) {
  // Every vector but the last is whole; `last` masks the final one.
  auto mask = [&](int v) { return v == V - 1 ? last : static_cast<__mmask16>(0xffff); };
  __m512 s[R][V];
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v)
      s[r][v] = accumulate ? _mm512_maskz_loadu_ps(mask(v), c + r * ldc + j + 16 * v) : _mm512_setzero_ps();
  }
  for (int kk = 0; kk < kc; ++kk) {
    const float* bp = b_rows[kk] + j;
    __m512 bv[V];
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) bv[v] = _mm512_maskz_loadu_ps(mask(v), bp + 16 * v);
#pragma GCC unroll 6
    for (int r = 0; r < R; ++r) {
      const __m512 x = _mm512_set1_ps(a[r * lda + kk]);
#pragma GCC unroll 2
      for (int v = 0; v < V; ++v) s[r][v] = _mm512_fmadd_ps(x, bv[v], s[r][v]);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) _mm512_mask_storeu_ps(c + r * ldc + j + 16 * v, mask(v), s[r][v]);
  }
}

// Columns [j, min(j + 32, n)) of one block of R rows, for one slice of B.
template <int R>
__attribute__((target("avx512f"))) void GemmAvx512Rows(const float* a, int lda, int kc, const float* const* b_rows,
                                                       int j, int n, float* c, size_t ldc, bool accumulate) {
  const int left = std::min(32, n - j);
  const __mmask16 last = static_cast<__mmask16>((1u << (left > 16 ? left - 16 : left)) - 1u);
  if (left > 16) {
    GemmAvx512Block<R, 2>(a, lda, kc, b_rows, j, last, c, ldc, accumulate);
  } else {
    GemmAvx512Block<R, 1>(a, lda, kc, b_rows, j, last, c, ldc, accumulate);
  }
}

struct Avx512Kernel {
  static constexpr int kColumns = 32;
  template <int R>
  static void Rows(const float* a, size_t lda, int kc, const float* const* b_rows, int j, int n, float* c, size_t ldc,
                   bool accumulate) {
    GemmAvx512Rows<R>(a, static_cast<int>(lda), kc, b_rows, j, n, c, ldc, accumulate);
  }
};

void GemmAvx512(const float* a, int rows, int k, const float* const* b_rows, int n, float* c, size_t ldc) {
  BlockedGemm<Avx512Kernel>(a, rows, k, 1, b_rows, n, c, ldc);
}
#else
void GemmAvx2(const float*, int, int, const float* const*, int, float*, size_t) {}
void GemmAvx512(const float*, int, int, const float* const*, int, float*, size_t) {}
#endif

// The widest fp32 GEMM the CPU and the limit allow (not the portable path).
void GemmVector(const float* a, int rows, int k, const float* const* b_rows, int n, float* c, size_t ldc) {
  if (Active() == KernelIsa::kAvx512) {
    GemmAvx512(a, rows, k, b_rows, n, c, ldc);
  } else {
    GemmAvx2(a, rows, k, b_rows, n, c, ldc);
  }
}

// ---- int8 kernels ---------------------------------------------------------
// Symmetric int8: q = round(x / scale) clamped to [-127, 127], held in int16
// lanes; products accumulate exactly in int32 (|q_w q_x| <= 16129, so even
// k = 2^17 terms cannot overflow).

constexpr int kLanes = 16;  // rows padded for one AVX2 (or two SSE2) register of int16
int PadK(int k) { return (k + kLanes - 1) / kLanes * kLanes; }

// fmin/fmax send a NaN to the bound instead of into an undefined cast.
inline int16_t QuantizeOne(float x, float inv_scale) {
  const float v = std::fmax(-127.0f, std::fmin(127.0f, x * inv_scale));
  return static_cast<int16_t>(v >= 0.0f ? v + 0.5f : v - 0.5f);
}

#if defined(__SSE2__)
inline int32_t HorizontalSum(__m128i v) {
  v = _mm_add_epi32(v, _mm_shuffle_epi32(v, _MM_SHUFFLE(1, 0, 3, 2)));
  v = _mm_add_epi32(v, _mm_shuffle_epi32(v, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtsi128_si32(v);
}
inline __m128i Load8(const int16_t* p) { return _mm_loadu_si128(reinterpret_cast<const __m128i*>(p)); }
#endif

// out[r] = w_r . x over n lanes (n a multiple of 8), for the four rows w_r.
inline void Dot4(const int16_t* w0, const int16_t* w1, const int16_t* w2, const int16_t* w3, const int16_t* x, int n,
                 int32_t* out) {
#if defined(__SSE2__)
  __m128i a0 = _mm_setzero_si128(), a1 = a0, a2 = a0, a3 = a0;
  for (int i = 0; i < n; i += 8) {
    const __m128i xv = Load8(x + i);
    a0 = _mm_add_epi32(a0, _mm_madd_epi16(Load8(w0 + i), xv));
    a1 = _mm_add_epi32(a1, _mm_madd_epi16(Load8(w1 + i), xv));
    a2 = _mm_add_epi32(a2, _mm_madd_epi16(Load8(w2 + i), xv));
    a3 = _mm_add_epi32(a3, _mm_madd_epi16(Load8(w3 + i), xv));
  }
  out[0] = HorizontalSum(a0);
  out[1] = HorizontalSum(a1);
  out[2] = HorizontalSum(a2);
  out[3] = HorizontalSum(a3);
#else
  int32_t s0 = 0, s1 = 0, s2 = 0, s3 = 0;
  for (int i = 0; i < n; ++i) {
    s0 += int32_t{w0[i]} * x[i];
    s1 += int32_t{w1[i]} * x[i];
    s2 += int32_t{w2[i]} * x[i];
    s3 += int32_t{w3[i]} * x[i];
  }
  out[0] = s0;
  out[1] = s1;
  out[2] = s2;
  out[3] = s3;
#endif
}

inline int32_t Dot1(const int16_t* w, const int16_t* x, int n) {
#if defined(__SSE2__)
  __m128i a = _mm_setzero_si128();
  for (int i = 0; i < n; i += 8) a = _mm_add_epi32(a, _mm_madd_epi16(Load8(w + i), Load8(x + i)));
  return HorizontalSum(a);
#else
  int32_t s = 0;
  for (int i = 0; i < n; ++i) s += int32_t{w[i]} * x[i];
  return s;
#endif
}

#if defined(__x86_64__)
// Dot4 with 16 lanes per step (AVX2 vpmaddwd), for CPUs that have it.
__attribute__((target("avx2"))) void Dot4Avx2(const int16_t* w0, const int16_t* w1, const int16_t* w2,
                                              const int16_t* w3, const int16_t* x, int n, int32_t* out) {
  __m256i a0 = _mm256_setzero_si256(), a1 = a0, a2 = a0, a3 = a0;
  for (int i = 0; i < n; i += 16) {
    const __m256i xv = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(x + i));
    a0 = _mm256_add_epi32(a0, _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w0 + i)), xv));
    a1 = _mm256_add_epi32(a1, _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w1 + i)), xv));
    a2 = _mm256_add_epi32(a2, _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w2 + i)), xv));
    a3 = _mm256_add_epi32(a3, _mm256_madd_epi16(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(w3 + i)), xv));
  }
  const __m256i* acc[4] = {&a0, &a1, &a2, &a3};
  for (int r = 0; r < 4; ++r) {
    __m128i v = _mm_add_epi32(_mm256_castsi256_si128(*acc[r]), _mm256_extracti128_si256(*acc[r], 1));
    v = _mm_add_epi32(v, _mm_shuffle_epi32(v, _MM_SHUFFLE(1, 0, 3, 2)));
    v = _mm_add_epi32(v, _mm_shuffle_epi32(v, _MM_SHUFFLE(2, 3, 0, 1)));
    out[r] = _mm_cvtsi128_si32(v);
  }
}
#endif

// y[o * row_stride + j * col_stride] = bias[o] + weight_scale[o] * input_scale
// * (q_o . x_j) for o < out and the n inputs x_j = x + j * k_padded: four
// weight rows at a time against every input, so the rows stay in L1 while
// the inputs stream.
void QuantGemm(const PolicyModel::QuantWeight& q, const float* bias, int out, const int16_t* x, int n, float* y,
               size_t row_stride, size_t col_stride) {
  const int k = q.k_padded;
#if defined(__x86_64__)
  const bool avx2 = VectorKernels();
#endif
  int o = 0;
  int32_t acc[4];
  for (; o + 4 <= out; o += 4) {
    const int16_t* w = q.values + static_cast<size_t>(o) * k;
    float scale[4];
    for (int r = 0; r < 4; ++r) scale[r] = q.weight_scale[o + r] * q.input_scale;
    for (int j = 0; j < n; ++j) {
      const int16_t* xj = x + static_cast<size_t>(j) * k;
#if defined(__x86_64__)
      if (avx2) {
        Dot4Avx2(w, w + k, w + 2 * k, w + 3 * k, xj, k, acc);
      } else {
        Dot4(w, w + k, w + 2 * k, w + 3 * k, xj, k, acc);
      }
#else
      Dot4(w, w + k, w + 2 * k, w + 3 * k, xj, k, acc);
#endif
      for (int r = 0; r < 4; ++r) y[(o + r) * row_stride + j * col_stride] = bias[o + r] + scale[r] * acc[r];
    }
  }
  for (; o < out; ++o) {
    const float scale = q.weight_scale[o] * q.input_scale;
    for (int j = 0; j < n; ++j) {
      y[o * row_stride + j * col_stride] =
          bias[o] + scale * Dot1(q.values + static_cast<size_t>(o) * k, x + static_cast<size_t>(j) * k, k);
    }
  }
}

void QuantMatVec(const PolicyModel::QuantWeight& q, const float* bias, int out, const int16_t* x, float* y,
                 size_t stride) {
  QuantGemm(q, bias, out, x, 1, y, stride, 0);
}

// x (n values) quantized with `scale` into q (k_padded lanes, the tail zero).
void QuantizeVector(const float* x, int n, float scale, int k_padded, int16_t* q) {
  const float inv = 1.0f / scale;
  for (int i = 0; i < n; ++i) q[i] = QuantizeOne(x[i], inv);
  for (int i = n; i < k_padded; ++i) q[i] = 0;
}

void Observe(ActivationRanges* ranges, int id, const float* x, size_t n) {
  if (!ranges) return;
  float m = ranges->max_abs[id];
  for (size_t i = 0; i < n; ++i) m = std::max(m, std::abs(x[i]));
  ranges->max_abs[id] = m;
}

// y = W x + b; `q` is scratch of at least l.q.k_padded lanes for an int8 layer.
void Apply(const PolicyModel::Linear& l, const float* x, float* y, int16_t* q, ActivationRanges* observer) {
  Observe(observer, l.id, x, l.in);
  if (l.q.values) {
    QuantizeVector(x, l.in, l.q.input_scale, l.q.k_padded, q);
    QuantMatVec(l.q, l.bias, l.out, q, y, 1);
    return;
  }
  Eigen::Map<const RowMat> w(l.weight, l.out, l.in);
  Eigen::Map<const Vec> xv(x, l.in);
  Eigen::Map<Vec> yv(y, l.out);
  yv.noalias() = w * xv;
  for (int o = 0; o < l.out; ++o) y[o] += l.bias[o];
}

void Relu(float* x, int n) {
  for (int i = 0; i < n; ++i) x[i] = std::max(x[i], 0.0f);
}

void Softmax(const float* logits, float* p, int n) {
  float m = logits[0];
  for (int i = 1; i < n; ++i) m = std::max(m, logits[i]);
  float s = 0;
  for (int i = 0; i < n; ++i) s += (p[i] = std::exp(logits[i] - m));
  for (int i = 0; i < n; ++i) p[i] /= s;
}

// A float is not finite exactly when its exponent bits are all set; the
// slow branch checks its whole image this way, four values per step.
bool AllFinite(const float* x, size_t n) {
  size_t i = 0;
#if defined(__SSE2__)
  const __m128i exponent = _mm_set1_epi32(0x7f800000);
  __m128i bad = _mm_setzero_si128();
  for (; i + 4 <= n; i += 4) {
    const __m128i v = _mm_and_si128(_mm_loadu_si128(reinterpret_cast<const __m128i*>(x + i)), exponent);
    bad = _mm_or_si128(bad, _mm_cmpeq_epi32(v, exponent));
  }
  if (_mm_movemask_epi8(bad) != 0) return false;
#endif
  for (; i < n; ++i) {
    if (!std::isfinite(x[i])) return false;
  }
  return true;
}

void Normalize(const ModelConfig& c, const float* proprio, float* pn) {
  for (int i = 0; i < kProprioSize; ++i) pn[i] = (proprio[i] - c.proprio_mean[i]) / c.proprio_std[i];
}

// The input offset of each of the 9 taps (ky * 3 + kx) of output pixels
// p0 .. p0 + n - 1 within one input plane, -1 where the tap falls in the
// zero padding: computed once per tile, shared by every input channel.
void TapOffsets(int p0, int n, int h, int w, int wo, int (*offsets)[kConvTile]) {
  for (int j = 0; j < n; ++j) {
    const int iy0 = 2 * ((p0 + j) / wo) - 1, ix0 = 2 * ((p0 + j) % wo) - 1;
    for (int ky = 0; ky < 3; ++ky) {
      for (int kx = 0; kx < 3; ++kx) {
        const int iy = iy0 + ky, ix = ix0 + kx;
        offsets[ky * 3 + kx][j] = (iy >= 0 && iy < h && ix >= 0 && ix < w) ? iy * w + ix : -1;
      }
    }
  }
}

// 3x3, stride 2, padding 1 convolution + bias + ReLU, as a stride-1
// convolution over the parity phases of the zero-padded input: phase (a, b)
// holds padded pixel (2i + a, 2j + b) at (i, j), (ho + 1) x (wo + 1) of them,
// so tap (ky, kx) of output pixel (oy, ox) is phase (ky % 2, kx % 2) at
// (oy + ky / 2, ox + kx / 2). Computed on an output grid one column wider
// than the output, the inputs of one tap for whole output rows are one
// contiguous run of its phase plane, which the AVX2 GEMM reads in place
// (the portable path copies the runs): splitting the phases touches each
// input value once, where an im2col tile gathers it up to 9 times. The
// extra column is dropped when a tile is stored.
struct ConvGrid {
  ConvGrid(int h, int w)
      : ho(h / 2),
        wo(w / 2),
        pitch(wo + 1),
        plane((ho + 1) * pitch),
        rows_per_tile(std::min(ho, std::max(1, kConvTileColumns / pitch))) {}
  // Output grid columns per GEMM tile, about: whole output rows of the wider grid.
  static constexpr int kConvTileColumns = 128;
  int ho, wo, pitch, plane, rows_per_tile;
  int tile_columns() const { return rows_per_tile * pitch; }
  // Where the run of tap (ky, kx) for the output rows from oy0 starts, in
  // pixels from the phases' start, for the 4 phase planes of `set` (an input
  // channel, or a VNNI channel group).
  size_t RunStart(int set, int tap, int oy0) const {
    const int ky = tap / 3, kx = tap % 3;
    return static_cast<size_t>(set * 4 + (ky % 2) * 2 + kx % 2) * plane + static_cast<size_t>(oy0 + ky / 2) * pitch +
           kx / 2;
  }
  // A run of the last phase plane may read one value past it (the dropped column).
  size_t phase_floats(int channels) const { return static_cast<size_t>(channels) * 4 * plane + 1; }
};

// dst[j] = src[2 j] for j < n.
void TakeEven(const float* src, int n, float* dst) {
  int j = 0;
#if defined(__SSE2__)
  // Four values from eight; stops one group early so no load passes src[2 n - 1].
  for (; j + 4 < n; j += 4) {
    const __m128 lo = _mm_loadu_ps(src + 2 * j), hi = _mm_loadu_ps(src + 2 * j + 4);
    _mm_storeu_ps(dst + j, _mm_shuffle_ps(lo, hi, _MM_SHUFFLE(2, 0, 2, 0)));
  }
#endif
  for (; j < n; ++j) dst[j] = src[2 * j];
}

// dst[i] = max(src[i] + b, 0) for i < n; max(0, x) keeps a NaN as std::max(x, 0) does.
void BiasRelu(const float* src, float b, int n, float* dst) {
  int i = 0;
#if defined(__SSE2__)
  const __m128 bv = _mm_set1_ps(b), zero = _mm_setzero_ps();
  for (; i + 4 <= n; i += 4) _mm_storeu_ps(dst + i, _mm_max_ps(zero, _mm_add_ps(_mm_loadu_ps(src + i), bv)));
#endif
  for (; i < n; ++i) dst[i] = std::max(src[i] + b, 0.0f);
}

void SplitPhases(const float* in, int channels, int h, int w, const ConvGrid& g, float* phases) {
  for (int ci = 0; ci < channels; ++ci) {
    const float* src = in + static_cast<size_t>(ci) * h * w;
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 2; ++b) {
        float* dst = phases + static_cast<size_t>(ci * 4 + a * 2 + b) * g.plane;
        for (int i = 0; i <= g.ho; ++i) {
          float* row = dst + i * g.pitch;
          const int y = 2 * i + a - 1;
          if (y < 0 || y >= h) {
            std::fill(row, row + g.pitch, 0.0f);
            continue;
          }
          const float* s = src + static_cast<size_t>(y) * w;
          if (b == 0) {
            row[0] = 0.0f;
            TakeEven(s + 1, g.wo, row + 1);
          } else {
            TakeEven(s, g.wo, row);
            row[g.wo] = 0.0f;
          }
        }
      }
    }
  }
}

// Scratch of the fp32 convolutions, sized by the slow branch at load.
struct ConvScratch {
  float* phases;
  const float** b_rows;  // in * 9
  float* tile;           // out x tile columns
  float* col;            // in * 9 x tile columns, the portable path's copy of the runs
};

void Conv3x3s2(const PolicyModel::Conv& conv, const float* in, int h, int w, float* out, const ConvScratch& scratch) {
  const ConvGrid g(h, w);
  const int k = conv.in * 9;
  const size_t p = static_cast<size_t>(g.ho) * g.wo;
  SplitPhases(in, conv.in, h, w, g, scratch.phases);
  const bool avx2 = VectorKernels();
  for (int oy0 = 0; oy0 < g.ho; oy0 += g.rows_per_tile) {
    const int rows = std::min(g.rows_per_tile, g.ho - oy0), n = rows * g.pitch;
    for (int ci = 0; ci < conv.in; ++ci) {
      for (int tap = 0; tap < 9; ++tap) scratch.b_rows[ci * 9 + tap] = scratch.phases + g.RunStart(ci, tap, oy0);
    }
    if (avx2) {
      GemmVector(conv.weight, conv.out, k, scratch.b_rows, n, scratch.tile, static_cast<size_t>(n));
    } else {
      for (int kk = 0; kk < k; ++kk)
        std::copy(scratch.b_rows[kk], scratch.b_rows[kk] + n, scratch.col + static_cast<size_t>(kk) * n);
      Eigen::Map<const RowMat> weight(conv.weight, conv.out, k);
      Eigen::Map<const RowMat> cols(scratch.col, k, n);
      Eigen::Map<RowMat> tile(scratch.tile, conv.out, n);
      TiledGemm(tile, weight, cols);
    }
    for (int co = 0; co < conv.out; ++co) {
      const float b = conv.bias[co];
      for (int r = 0; r < rows; ++r) {
        BiasRelu(scratch.tile + static_cast<size_t>(co) * n + r * g.pitch, b, g.wo,
                 out + co * p + static_cast<size_t>(oy0 + r) * g.wo);
      }
    }
  }
}

// The int8 convolution: the input quantized once, im2col on the quantized
// values into pixel-major rows (one row of k_padded lanes per output pixel),
// then every output channel's dot product with each row.
void Conv3x3s2Quant(const PolicyModel::Conv& conv, const float* in, int h, int w, float* out, int16_t* qin,
                    int16_t* col) {
  const int ho = h / 2, wo = w / 2, p = ho * wo, k = conv.in * 9, kp = conv.q.k_padded;
  const float inv = 1.0f / conv.q.input_scale;
  const size_t n_in = static_cast<size_t>(conv.in) * h * w;
  for (size_t i = 0; i < n_in; ++i) qin[i] = QuantizeOne(in[i], inv);
  for (int p0 = 0; p0 < p; p0 += kConvTile) {
    const int n = std::min(kConvTile, p - p0);
    int offsets[9][kConvTile];
    TapOffsets(p0, n, h, w, wo, offsets);
    for (int j = 0; j < n; ++j) {
      int16_t* row = col + static_cast<size_t>(j) * kp;
      for (int ci = 0; ci < conv.in; ++ci) {
        const int16_t* plane = qin + static_cast<size_t>(ci) * h * w;
        for (int tap = 0; tap < 9; ++tap)
          row[ci * 9 + tap] = offsets[tap][j] >= 0 ? plane[offsets[tap][j]] : int16_t{0};
      }
      for (int i = k; i < kp; ++i) row[i] = 0;
    }
    QuantGemm(conv.q, conv.bias, conv.out, col, n, out + p0, static_cast<size_t>(p), 1);
  }
  Relu(out, conv.out * p);
}

// ---- int8 convolution with AVX-512 VNNI ---------------------------------------
// vpdpbusd multiplies 64 unsigned by 64 signed bytes and adds each group of
// four products into one of 16 int32 lanes: four times the multiply-adds of
// an fp32 FMA per instruction. The convolution keeps the fp32 one's shape
// (parity phases, runs read in place, blocks of 6 rows x 32 pixels, slices
// and row blocks) with 4 input channels per 32-bit lane: the phases hold,
// per pixel, the rounded inputs of 4 consecutive channels as q + 128 (the
// kernel's operand is unsigned), and Conv::vnni the matching weights.
// Integer sums are exact in any order, so the outputs are bit-identical to
// the int16 kernels' (tests/policy/int8_test.cc).

// Scratch of the VNNI convolutions, sized by the slow branch at load.
struct VnniScratch {
  uint8_t* phases;         // groups x 4 phases x plane x 4 bytes, + kVnniSlack
  const uint8_t** b_rows;  // groups * 9
  int32_t* tile;           // out x tile columns
  uint8_t* uplanes;        // 4 input planes, rounded (q + 128)
  uint8_t* urows;          // 4 x row_capacity: one phase row of each of 4 channels
  int row_capacity;
};
// A run may read one pixel (4 bytes) past the last phase plane (the dropped column).
constexpr int kVnniSlack = 4;

#if defined(__x86_64__)
// out[i] = QuantizeOne(x[i], inv) + 128, 16 at a time; the same operations
// as QuantizeOne, so the same values. (GCC 12's AVX-512 headers pass an
// undefined vector as the unused merge source of unmasked operations, which
// -Wmaybe-uninitialized reports.)
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
__attribute__((target("avx512f"))) void QuantizeU8(const float* x, int n, float inv, uint8_t* out) {
  const __m512 vinv = _mm512_set1_ps(inv), hi = _mm512_set1_ps(127.0f), lo = _mm512_set1_ps(-127.0f);
  const __m512 half = _mm512_set1_ps(0.5f), neg_half = _mm512_set1_ps(-0.5f), zero = _mm512_setzero_ps();
  const __m512i offset = _mm512_set1_epi32(128);
  for (int i = 0; i < n; i += 16) {
    const __mmask16 lanes = static_cast<__mmask16>(n - i >= 16 ? 0xffffu : (1u << (n - i)) - 1u);
    // min(v, 127) takes 127 for a NaN, as fmin(127, NaN) does.
    const __m512 v = _mm512_max_ps(_mm512_min_ps(_mm512_mul_ps(_mm512_maskz_loadu_ps(lanes, x + i), vinv), hi), lo);
    const __mmask16 nonneg = _mm512_cmp_ps_mask(v, zero, _CMP_GE_OQ);
    const __m512 r = _mm512_add_ps(v, _mm512_mask_blend_ps(nonneg, neg_half, half));
    const __m512i q = _mm512_add_epi32(_mm512_cvttps_epi32(r), offset);
    _mm512_mask_cvtepi32_storeu_epi8(out + i, lanes, q);
  }
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif

// Interleaves 4 rows of n bytes: out[4 j + c] = rows[c][j].
void Interleave4(const uint8_t* r0, const uint8_t* r1, const uint8_t* r2, const uint8_t* r3, int n, uint8_t* out) {
  int j = 0;
  for (; j + 16 <= n; j += 16) {
    auto load = [&](const uint8_t* r) { return _mm_loadu_si128(reinterpret_cast<const __m128i*>(r + j)); };
    const __m128i a = load(r0), b = load(r1), c = load(r2), d = load(r3);
    const __m128i ab_lo = _mm_unpacklo_epi8(a, b), ab_hi = _mm_unpackhi_epi8(a, b);
    const __m128i cd_lo = _mm_unpacklo_epi8(c, d), cd_hi = _mm_unpackhi_epi8(c, d);
    __m128i* o = reinterpret_cast<__m128i*>(out + 4 * j);
    _mm_storeu_si128(o, _mm_unpacklo_epi16(ab_lo, cd_lo));
    _mm_storeu_si128(o + 1, _mm_unpackhi_epi16(ab_lo, cd_lo));
    _mm_storeu_si128(o + 2, _mm_unpacklo_epi16(ab_hi, cd_hi));
    _mm_storeu_si128(o + 3, _mm_unpackhi_epi16(ab_hi, cd_hi));
  }
  for (; j < n; ++j) {
    out[4 * j] = r0[j];
    out[4 * j + 1] = r1[j];
    out[4 * j + 2] = r2[j];
    out[4 * j + 3] = r3[j];
  }
}

// dst[j] = src[2 j] for j < n, bytes.
void TakeEvenBytes(const uint8_t* src, int n, uint8_t* dst) {
  int j = 0;
  const __m128i low = _mm_set1_epi16(0x00ff);
  // Sixteen values from 32; stops one group early so no load passes src[2 n - 1].
  for (; j + 16 < n; j += 16) {
    const __m128i a = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + 2 * j));
    const __m128i b = _mm_loadu_si128(reinterpret_cast<const __m128i*>(src + 2 * j + 16));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(dst + j),
                     _mm_packus_epi16(_mm_and_si128(a, low), _mm_and_si128(b, low)));
  }
  for (; j < n; ++j) dst[j] = src[2 * j];
}

// The input's phases, rounded on the layer's grid, 4 channels per pixel
// (a missing channel and the zero padding are q = 0, i.e. 128): the 4
// channels of a group rounded whole, then each phase row taken from their
// rows and interleaved.
void SplitPhasesU8(const float* in, int channels, int h, int w, const ConvGrid& g, float inv,
                   const VnniScratch& scratch) {
  const int groups = (channels + 3) / 4;
  const size_t plane_in = static_cast<size_t>(h) * w;
  for (int gi = 0; gi < groups; ++gi) {
    for (int c = 0; c < 4 && gi * 4 + c < channels; ++c)
      QuantizeU8(in + (gi * 4 + c) * plane_in, static_cast<int>(plane_in), inv, scratch.uplanes + c * plane_in);
    for (int a = 0; a < 2; ++a) {
      for (int b = 0; b < 2; ++b) {
        uint8_t* dst = scratch.phases + (static_cast<size_t>(gi * 4 + a * 2 + b) * g.plane) * 4;
        for (int i = 0; i <= g.ho; ++i) {
          const int y = 2 * i + a - 1;
          uint8_t* u[4];
          for (int c = 0; c < 4; ++c) {
            u[c] = scratch.urows + static_cast<size_t>(c) * scratch.row_capacity;
            if (y < 0 || y >= h || gi * 4 + c >= channels) {
              std::fill(u[c], u[c] + g.pitch, uint8_t{128});
              continue;
            }
            const uint8_t* src = scratch.uplanes + c * plane_in + static_cast<size_t>(y) * w;
            if (b == 0) {
              u[c][0] = 128;
              TakeEvenBytes(src + 1, g.wo, u[c] + 1);
            } else {
              TakeEvenBytes(src, g.wo, u[c]);
              u[c][g.wo] = 128;
            }
          }
          Interleave4(u[0], u[1], u[2], u[3], g.pitch, dst + static_cast<size_t>(i) * g.pitch * 4);
        }
      }
    }
  }
}

template <int R, int V>
__attribute__((target("avx512f,avx512vnni"))) inline void VnniBlock(const int8_t* w, size_t w_stride, int kgc,
                                                                    const uint8_t* const* b_rows, int j, __mmask16 last,
                                                                    int32_t* c, size_t ldc, bool accumulate) {
  auto mask = [&](int v) { return v == V - 1 ? last : static_cast<__mmask16>(0xffff); };
  __m512i s[R][V];
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v)
      s[r][v] = accumulate ? _mm512_maskz_loadu_epi32(mask(v), c + r * ldc + j + 16 * v) : _mm512_setzero_si512();
  }
  for (int kg = 0; kg < kgc; ++kg) {
    const uint8_t* bp = b_rows[kg] + 4 * static_cast<size_t>(j);
    __m512i bv[V];
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) bv[v] = _mm512_maskz_loadu_epi32(mask(v), bp + 64 * v);
#pragma GCC unroll 6
    for (int r = 0; r < R; ++r) {
      int32_t quad;
      std::memcpy(&quad, w + r * w_stride + 4 * static_cast<size_t>(kg), 4);
      const __m512i x = _mm512_set1_epi32(quad);
#pragma GCC unroll 2
      for (int v = 0; v < V; ++v) s[r][v] = _mm512_dpbusd_epi32(s[r][v], bv[v], x);
    }
  }
#pragma GCC unroll 6
  for (int r = 0; r < R; ++r) {
#pragma GCC unroll 2
    for (int v = 0; v < V; ++v) _mm512_mask_storeu_epi32(c + r * ldc + j + 16 * v, mask(v), s[r][v]);
  }
}

template <int R>
__attribute__((target("avx512f,avx512vnni"))) void VnniRows(const int8_t* w, size_t w_stride, int kgc,
                                                            const uint8_t* const* b_rows, int j, int n, int32_t* c,
                                                            size_t ldc, bool accumulate) {
  const int left = std::min(32, n - j);
  const __mmask16 last = static_cast<__mmask16>((1u << (left > 16 ? left - 16 : left)) - 1u);
  if (left > 16) {
    VnniBlock<R, 2>(w, w_stride, kgc, b_rows, j, last, c, ldc, accumulate);
  } else {
    VnniBlock<R, 1>(w, w_stride, kgc, b_rows, j, last, c, ldc, accumulate);
  }
}

struct VnniKernel {
  static constexpr int kColumns = 32;
  template <int R>
  static void Rows(const int8_t* w, size_t w_stride, int kgc, const uint8_t* const* b_rows, int j, int n, int32_t* c,
                   size_t ldc, bool accumulate) {
    VnniRows<R>(w, w_stride, kgc, b_rows, j, n, c, ldc, accumulate);
  }
};

// c[r * ldc + j] = sum over the kg groups of the 4-byte products of row r's
// weights (w + r * 4 kg bytes) and b_rows[group][4 j ..].
void VnniGemm(const int8_t* w, int rows, int kg, const uint8_t* const* b_rows, int n, int32_t* c, size_t ldc) {
  BlockedGemm<VnniKernel>(w, rows, kg, 4, b_rows, n, c, ldc);
}

// dst[i] = max(0, bias + scale * (src[i] - offset)) for i < n: the int8
// kernels' float epilogue, bit for bit (a separate multiply and add).
void DequantizeRelu(const int32_t* src, int32_t offset, float scale, float bias, int n, float* dst) {
  const __m128i off = _mm_set1_epi32(offset);
  const __m128 vs = _mm_set1_ps(scale), vb = _mm_set1_ps(bias), zero = _mm_setzero_ps();
  int i = 0;
  for (; i + 4 <= n; i += 4) {
    const __m128i q = _mm_sub_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(src + i)), off);
    _mm_storeu_ps(dst + i, _mm_max_ps(zero, _mm_add_ps(vb, _mm_mul_ps(vs, _mm_cvtepi32_ps(q)))));
  }
  for (; i < n; ++i) dst[i] = std::max(bias + scale * static_cast<float>(src[i] - offset), 0.0f);
}

void Conv3x3s2Vnni(const PolicyModel::Conv& conv, const float* in, int h, int w, float* out,
                   const VnniScratch& scratch) {
  const ConvGrid g(h, w);
  const size_t p = static_cast<size_t>(g.ho) * g.wo;
  const int kg = conv.groups * 9;
  SplitPhasesU8(in, conv.in, h, w, g, 1.0f / conv.q.input_scale, scratch);
  for (int oy0 = 0; oy0 < g.ho; oy0 += g.rows_per_tile) {
    const int rows = std::min(g.rows_per_tile, g.ho - oy0), n = rows * g.pitch;
    for (int gi = 0; gi < conv.groups; ++gi) {
      for (int tap = 0; tap < 9; ++tap) scratch.b_rows[gi * 9 + tap] = scratch.phases + 4 * g.RunStart(gi, tap, oy0);
    }
    VnniGemm(conv.vnni, conv.out, kg, scratch.b_rows, n, scratch.tile, static_cast<size_t>(n));
    for (int co = 0; co < conv.out; ++co) {
      const float scale = conv.q.weight_scale[co] * conv.q.input_scale;
      for (int r = 0; r < rows; ++r) {
        DequantizeRelu(scratch.tile + static_cast<size_t>(co) * n + r * g.pitch, conv.vnni_offset[co], scale,
                       conv.bias[co], g.wo, out + co * p + static_cast<size_t>(oy0 + r) * g.wo);
      }
    }
  }
}
#else
void Conv3x3s2Vnni(const PolicyModel::Conv&, const float*, int, int, float*, const VnniScratch&) {}
#endif

}  // namespace

void LimitKernels(KernelIsa widest) { g_kernel_limit.store(static_cast<int>(widest), std::memory_order_relaxed); }
KernelIsa ActiveKernels() { return Active(); }
KernelIsa CpuKernels() { return CpuIsa(); }
bool CpuHasInt8DotProduct() { return CpuHasVnni(); }
const char* KernelIsaName(KernelIsa isa) {
  switch (isa) {
    case KernelIsa::kPortable: return "portable";
    case KernelIsa::kAvx2: return "avx2";
    case KernelIsa::kAvx512: return "avx512";
  }
  return "?";
}

const char* RunStatusName(RunStatus status) {
  switch (status) {
    case RunStatus::kOk: return "ok";
    case RunStatus::kNonFiniteInput: return "non-finite input";
    case RunStatus::kBadToken: return "instruction token out of range";
    case RunStatus::kNonFiniteOutput: return "non-finite output";
  }
  return "?";
}

PolicyModel::PolicyModel(ModelFile file) : file_(std::move(file)) {
  const ModelFile& f = file_;
  // One buffer for every widened int8 weight, sized first so the pointers
  // into it stay valid.
  size_t widened = 0;
  for (const auto& [name, view] : f.tensors()) {
    if (view.dtype == DType::kInt8)
      widened += static_cast<size_t>(view.shape[0]) * PadK(static_cast<int>(view.elements() / view.shape[0]));
  }
  widened_.assign(widened, 0);
  auto linear = [&](const std::string& name) {
    const TensorView& w = f.tensor(name + ".weight");
    Linear l;
    l.bias = F32(f, name + ".bias");
    l.out = static_cast<int>(w.shape[0]);
    l.in = static_cast<int>(w.shape[1]);
    l.id = static_cast<int>(layer_names_.size());
    layer_names_.push_back(name);
    ResolveQuant(name, l.in, &l.q, &l.weight);
    return l;
  };
  for (int i = 0; i < 4; ++i) {
    const std::string name = "enc.conv" + std::to_string(i);
    const TensorView& w = f.tensor(name + ".weight");
    Conv& cv = conv[i];
    cv.bias = F32(f, name + ".bias");
    cv.out = static_cast<int>(w.shape[0]);
    cv.in = static_cast<int>(w.shape[1]);
    cv.id = static_cast<int>(layer_names_.size());
    layer_names_.push_back(name);
    ResolveQuant(name, cv.in * 9, &cv.q, &cv.weight);
  }
  // The VNNI kernel's weights, whenever the CPU could take it (LimitKernels
  // may allow it after load).
  if (CpuHasVnni()) {
    size_t bytes = 0, rows = 0;
    for (const Conv& cv : conv) {
      if (!cv.q.values) continue;
      bytes += static_cast<size_t>(cv.out) * ((cv.in + 3) / 4) * 9 * 4;
      rows += cv.out;
    }
    vnni_.assign(bytes, 0);
    vnni_offsets_.assign(rows, 0);
    int8_t* dst = vnni_.data();
    int32_t* offset = vnni_offsets_.data();
    for (int i = 0; i < 4; ++i) {
      Conv& cv = conv[i];
      if (!cv.q.values) continue;
      const int8_t* wq = f.tensor("enc.conv" + std::to_string(i) + ".weight").i8();
      const int k = cv.in * 9;
      cv.groups = (cv.in + 3) / 4;
      cv.vnni = dst;
      cv.vnni_offset = offset;
      for (int o = 0; o < cv.out; ++o) {
        int32_t sum = 0;
        for (int gi = 0; gi < cv.groups; ++gi) {
          for (int tap = 0; tap < 9; ++tap) {
            for (int c = 0; c < 4; ++c) {
              const int ci = gi * 4 + c;
              const int8_t v = ci < cv.in ? wq[static_cast<size_t>(o) * k + ci * 9 + tap] : int8_t{0};
              *dst++ = v;
              sum += v;
            }
          }
        }
        *offset++ = 128 * sum;
      }
    }
  }
  token_proj = linear("enc.token_proj");
  global_proj = linear("enc.global_proj");
  proprio_fc1 = linear("enc.proprio_fc1");
  proprio_fc2 = linear("enc.proprio_fc2");
  fuse = linear("enc.fuse");
  intent = linear("intent");
  instr_embed = F32(f, "enc.instr_embed.weight");
  const Variant v = config().variant;
  if (v == Variant::kFull || v == Variant::kNoGate || v == Variant::kRegression) {
    head_fc1 = linear("sign.fc1");
    head_fc2 = linear("sign.fc2");
  } else if (v == Variant::kPresence) {
    head_fc1 = linear("presence.fc1");
    head_fc2 = linear("presence.fc2");
  }
  fast_proprio_fc1 = linear("fast.proprio_fc1");
  fast_proprio_fc2 = linear("fast.proprio_fc2");
  for (auto [stream, name] : {std::pair{&base, "base"}, std::pair{&arm, "arm"}}) {
    const std::string p = name;
    stream->q = linear(p + ".q");
    stream->k = linear(p + ".k");
    stream->v = linear(p + ".v");
    stream->fc1 = linear(p + ".fc1");
    stream->cmd = linear(p + ".cmd");
    stream->opt = linear(p + ".opt");
  }
  gate_w = F32(f, "gate.w");
}

void PolicyModel::ResolveQuant(const std::string& layer, int k, QuantWeight* q, const float** weight) {
  const TensorView& w = file_.tensor(layer + ".weight");
  if (w.dtype == DType::kFloat32) {
    *weight = w.f32();
    return;
  }
  // The loader has checked the scales' presence, shapes and positivity.
  const int out = static_cast<int>(w.shape[0]);
  q->k_padded = PadK(k);
  q->weight_scale = F32(file_, layer + ".weight" + kWeightScaleSuffix);
  q->input_scale = F32(file_, layer + kInputScaleSuffix)[0];
  int16_t* dst = widened_.data() + widened_used_;
  for (int o = 0; o < out; ++o) {
    for (int i = 0; i < k; ++i) dst[static_cast<size_t>(o) * q->k_padded + i] = w.i8()[static_cast<size_t>(o) * k + i];
  }
  widened_used_ += static_cast<size_t>(out) * q->k_padded;
  q->values = dst;
}

std::shared_ptr<const PolicyModel> PolicyModel::Load(const std::filesystem::path& path) {
  return std::make_shared<const PolicyModel>(ModelFile::Open(path));
}

void FillRgbd(const uint8_t* rgb, const uint16_t* depth_mm, int height, int width, float* out) {
  const size_t n = static_cast<size_t>(height) * width;
  for (size_t i = 0; i < n; ++i) {
    for (int ch = 0; ch < 3; ++ch) out[ch * n + i] = rgb[3 * i + ch] / 255.0f;
    out[3 * n + i] = std::min<float>(depth_mm[i], 2000.0f) / 2000.0f;
  }
}

SlowBranch::SlowBranch(std::shared_ptr<const PolicyModel> model) : model_(std::move(model)) {
  const ModelConfig& c = model_->config();
  const int d = c.feature_dim();
  size_t largest = 0, phases = 0, rows = model_->token_proj.in, tile = 0, col = 0;
  int h = c.image_height, w = c.image_width;
  for (int i = 0; i < 4; ++i) {
    const PolicyModel::Conv& conv = model_->conv[i];
    const ConvGrid g(h, w);
    phases = std::max(phases, g.phase_floats(conv.in));
    rows = std::max(rows, static_cast<size_t>(conv.in) * 9);
    tile = std::max(tile, static_cast<size_t>(conv.out) * g.tile_columns());
    col = std::max(col, static_cast<size_t>(conv.in) * 9 * g.tile_columns());
    h /= 2;
    w /= 2;
    largest = std::max(largest, static_cast<size_t>(conv.out) * h * w);
  }
  act_[0].assign(largest, 0.0f);
  act_[1].assign(largest, 0.0f);
  phases_.assign(phases, 0.0f);
  b_rows_.assign(rows, nullptr);
  tile_.assign(tile, 0.0f);
  col_.assign(col, 0.0f);
  if (model_->quantized()) {
    // Quantized inputs: the largest conv input, the tokens' transposed input,
    // any linear input; and the im2col tile.
    size_t qin = static_cast<size_t>(PadK(3 * d)) + kProprioSize + kLanes;
    size_t qcol = 0;
    int hh = c.image_height, ww = c.image_width;
    for (int i = 0; i < 4; ++i) {
      qin = std::max(qin, static_cast<size_t>(model_->conv[i].in) * hh * ww);
      qcol = std::max(qcol, static_cast<size_t>(PadK(model_->conv[i].in * 9)) * kConvTile);
      hh /= 2;
      ww /= 2;
    }
    qin = std::max(qin, static_cast<size_t>(c.tokens()) * PadK(model_->token_proj.in));
    qin_.assign(qin, 0);
    qcol_.assign(qcol, 0);
    size_t uphases = 0, ub_rows = 0, itile = 0, uplanes = 0;
    int row = 0;
    hh = c.image_height;
    ww = c.image_width;
    for (int i = 0; i < 4; ++i) {
      const PolicyModel::Conv& conv = model_->conv[i];
      if (conv.vnni) {
        const ConvGrid g(hh, ww);
        uphases = std::max(uphases, static_cast<size_t>(conv.groups) * 4 * g.plane * 4 + kVnniSlack);
        ub_rows = std::max(ub_rows, static_cast<size_t>(conv.groups) * 9);
        itile = std::max(itile, static_cast<size_t>(conv.out) * g.tile_columns());
        row = std::max(row, g.pitch);
        uplanes = std::max(uplanes, 4 * static_cast<size_t>(hh) * ww);
      }
      hh /= 2;
      ww /= 2;
    }
    uphases_.assign(uphases, 0);
    ub_rows_.assign(ub_rows, nullptr);
    itile_.assign(itile, 0);
    uplanes_.assign(uplanes, 0);
    urows_.assign(4 * static_cast<size_t>(row), 0);
    vnni_row_ = row;
  }
  tokens_.assign(static_cast<size_t>(c.tokens()) * d, 0.0f);
  tokens_t_.assign(tokens_.size(), 0.0f);
  for (auto* v : {&z_, &glob_, &instr_, &h_, &ps_, &head_h_}) v->assign(d, 0.0f);
  pn_.assign(kProprioSize, 0.0f);
  cat_.assign(3 * d, 0.0f);
  sign_logits_.assign(c.variant == Variant::kPresence ? 1 : c.sign_logits_size(), 0.0f);
}

RunStatus SlowBranch::Run(const float* rgbd, const int32_t* instruction, const float* proprio) {
  const PolicyModel& m = *model_;
  const ModelConfig& c = m.config();
  const int d = c.feature_dim(), t = c.tokens();
  const size_t pixels = static_cast<size_t>(c.image_height) * c.image_width;
  if (!AllFinite(rgbd, 4 * pixels) || !AllFinite(proprio, kProprioSize)) return RunStatus::kNonFiniteInput;
  for (int i = 0; i < kInstructionLength; ++i) {
    if (instruction[i] < 0 || instruction[i] >= c.vocab_size) return RunStatus::kBadToken;
  }

  // Encoder convolutions.
  const float* x = rgbd;
  int h = c.image_height, w = c.image_width;
  for (int i = 0; i < 4; ++i) {
    float* out = act_[i % 2].data();
    Observe(observer_, m.conv[i].id, x, static_cast<size_t>(m.conv[i].in) * h * w);
    if (m.conv[i].vnni && Active() == KernelIsa::kAvx512) {
      Conv3x3s2Vnni(m.conv[i], x, h, w, out,
                    {uphases_.data(), ub_rows_.data(), itile_.data(), uplanes_.data(), urows_.data(), vnni_row_});
    } else if (m.conv[i].q.values) {
      Conv3x3s2Quant(m.conv[i], x, h, w, out, qin_.data(), qcol_.data());
    } else {
      Conv3x3s2(m.conv[i], x, h, w, out, {phases_.data(), b_rows_.data(), tile_.data(), col_.data()});
    }
    x = out;
    h /= 2;
    w /= 2;
  }
  // tokens = X^T W^T + b: X is CHW (4c x T), i.e. T x 4c column-major.
  const int c4 = m.token_proj.in;
  Observe(observer_, m.token_proj.id, x, static_cast<size_t>(c4) * t);
  if (m.token_proj.q.values) {
    // Quantized and transposed to token-major rows, then one dot product per (token, feature).
    const PolicyModel::QuantWeight& q = m.token_proj.q;
    const float inv = 1.0f / q.input_scale;
    for (int i = 0; i < t; ++i) {
      int16_t* row = qin_.data() + static_cast<size_t>(i) * q.k_padded;
      for (int ch = 0; ch < c4; ++ch) row[ch] = QuantizeOne(x[static_cast<size_t>(ch) * t + i], inv);
      for (int ch = c4; ch < q.k_padded; ++ch) row[ch] = 0;
    }
    QuantGemm(q, m.token_proj.bias, d, qin_.data(), t, tokens_.data(), 1, static_cast<size_t>(d));
  } else if (VectorKernels()) {
    // tokens^T (D x T) = W (D x 4c) X (4c x T), then transposed with the bias.
    for (int ch = 0; ch < c4; ++ch) b_rows_[ch] = x + static_cast<size_t>(ch) * t;
    GemmVector(m.token_proj.weight, d, c4, b_rows_.data(), t, tokens_t_.data(), static_cast<size_t>(t));
    for (int i = 0; i < t; ++i) {
      for (int j = 0; j < d; ++j) {
        tokens_[static_cast<size_t>(i) * d + j] = tokens_t_[static_cast<size_t>(j) * t + i] + m.token_proj.bias[j];
      }
    }
  } else {
    Eigen::Map<const ColMat> xt(x, t, c4);
    Eigen::Map<const RowMat> wtp(m.token_proj.weight, d, c4);
    Eigen::Map<RowMat> tok(tokens_.data(), t, d);
    TiledGemm(tok, xt, wtp.transpose());
    for (int i = 0; i < t; ++i) {
      for (int j = 0; j < d; ++j) tokens_[static_cast<size_t>(i) * d + j] += m.token_proj.bias[j];
    }
  }
  // glob = relu(global_proj(mean_t tokens)), into cat[0:D].
  std::fill(h_.begin(), h_.end(), 0.0f);
  for (int i = 0; i < t; ++i) {
    for (int j = 0; j < d; ++j) h_[j] += tokens_[static_cast<size_t>(i) * d + j];
  }
  for (int j = 0; j < d; ++j) h_[j] /= static_cast<float>(t);
  Apply(m.global_proj, h_.data(), cat_.data(), qin_.data(), observer_);
  Relu(cat_.data(), d);
  // Masked mean of the instruction embeddings, into cat[D:2D].
  float* instr = cat_.data() + d;
  std::fill(instr, instr + d, 0.0f);
  int count = 0;
  for (int i = 0; i < kInstructionLength; ++i) {
    if (instruction[i] == 0) continue;
    const float* e = m.instr_embed + static_cast<size_t>(instruction[i]) * d;
    for (int j = 0; j < d; ++j) instr[j] += e[j];
    ++count;
  }
  if (count > 0) {
    for (int j = 0; j < d; ++j) instr[j] /= static_cast<float>(count);
  }
  // Proprioception, into cat[2D:3D].
  Normalize(c, proprio, pn_.data());
  Apply(m.proprio_fc1, pn_.data(), h_.data(), qin_.data(), observer_);
  Relu(h_.data(), d);
  Apply(m.proprio_fc2, h_.data(), cat_.data() + 2 * d, qin_.data(), observer_);
  Relu(cat_.data() + 2 * d, d);
  // z and intent.
  Apply(m.fuse, cat_.data(), z_.data(), qin_.data(), observer_);
  Relu(z_.data(), d);
  Apply(m.intent, z_.data(), intent_.data(), qin_.data(), observer_);
  // Sign head.
  g_ = 0.0f;
  sign_p_ = {0.0f, 0.0f, 1.0f};
  if (!sign_logits_.empty()) {
    Apply(m.head_fc1, z_.data(), head_h_.data(), qin_.data(), observer_);
    Relu(head_h_.data(), d);
    Apply(m.head_fc2, head_h_.data(), sign_logits_.data(), qin_.data(), observer_);
    if (c.variant == Variant::kFull || c.variant == Variant::kNoGate) {
      Softmax(sign_logits_.data(), sign_p_.data(), 3);
      g_ = sign_p_[0] - sign_p_[1];
    } else if (c.variant == Variant::kRegression) {
      g_ = std::tanh(sign_logits_[0]);
      sign_p_ = {std::max(g_, 0.0f), std::max(-g_, 0.0f), 1.0f - std::abs(g_)};
    }
  }
  if (!AllFinite(tokens_.data(), tokens_.size()) || !AllFinite(z_.data(), d) ||
      !AllFinite(intent_.data(), kNumOptions) || !std::isfinite(g_)) {
    return RunStatus::kNonFiniteOutput;
  }
  return RunStatus::kOk;
}

FastBranch::FastBranch(std::shared_ptr<const PolicyModel> model) : model_(std::move(model)) {
  const ModelConfig& c = model_->config();
  const int d = c.feature_dim();
  pn_.assign(kProprioSize, 0.0f);
  for (auto* v : {&h_, &pf_, &q0_, &q_, &u_, &tbar_, &ctx_, &hid_}) v->assign(d, 0.0f);
  scores_.assign(c.tokens(), 0.0f);
  cat_.assign(2 * d, 0.0f);
  cmd_base_.assign(3 * c.action_chunk, 0.0f);
  cmd_arm_.assign(3 * c.action_chunk, 0.0f);
  commands_.assign(kCommandSize * c.action_chunk, 0.0f);
  if (model_->quantized()) qin_.assign(PadK(2 * d) + PadK(kProprioSize), 0);
}

RunStatus FastBranch::Run(const SlowFeatures& features, float g, const float* proprio) {
  const PolicyModel& m = *model_;
  const ModelConfig& c = m.config();
  const int d = c.feature_dim(), t = c.tokens(), k = c.action_chunk;
  if (!AllFinite(proprio, kProprioSize) || !std::isfinite(g)) return RunStatus::kNonFiniteInput;
  Normalize(c, proprio, pn_.data());
  Apply(m.fast_proprio_fc1, pn_.data(), h_.data(), qin_.data(), observer_);
  Relu(h_.data(), d);
  Apply(m.fast_proprio_fc2, h_.data(), pf_.data(), qin_.data(), observer_);
  Relu(pf_.data(), d);
  for (int j = 0; j < d; ++j) q0_[j] = features.z[j] + pf_[j];

  Eigen::Map<const RowMat> tok(features.tokens, t, d);
  const float inv_sqrt_d = 1.0f / std::sqrt(static_cast<float>(d));
  for (auto [s, cmd, opt] : {std::tuple{&m.base, &cmd_base_, &opt_base_}, std::tuple{&m.arm, &cmd_arm_, &opt_arm_}}) {
    Apply(s->q, q0_.data(), q_.data(), qin_.data(), observer_);
    // k_t.q = tokens_t.(Wk^T q) + bk.q; the constant bk.q cancels in the
    // softmax. ctx = sum_t a_t (Wv tokens_t + bv) = Wv (sum_t a_t tokens_t) + bv.
    // Both identities are exact and save the two T x D x D projections.
    // k and v take the tokens in the contract graph: that is their range.
    Observe(observer_, s->k.id, features.tokens, static_cast<size_t>(t) * d);
    Observe(observer_, s->v.id, features.tokens, static_cast<size_t>(t) * d);
    Eigen::Map<Vec> u(u_.data(), d);
    if (s->k.q.values) {
      // Wk^T q with Wk's int8 rows: the per-row scale folds into q.
      u.setZero();
      for (int o = 0; o < d; ++o) {
        const float qo = q_[o] * s->k.q.weight_scale[o];
        const int16_t* row = s->k.q.values + static_cast<size_t>(o) * s->k.q.k_padded;
        for (int i = 0; i < d; ++i) u_[i] += qo * static_cast<float>(row[i]);
      }
    } else {
      Eigen::Map<const RowMat> wk(s->k.weight, d, d);
      u.noalias() = wk.transpose() * Eigen::Map<const Vec>(q_.data(), d);
    }
    Eigen::Map<Vec> scores(scores_.data(), t);
    scores.noalias() = tok * u;
    for (int i = 0; i < t; ++i) scores_[i] *= inv_sqrt_d;
    Softmax(scores_.data(), scores_.data(), t);
    Eigen::Map<Vec> tbar(tbar_.data(), d);
    tbar.noalias() = tok.transpose() * scores;
    Apply(s->v, tbar_.data(), cat_.data(), qin_.data(), nullptr);
    std::copy(q0_.begin(), q0_.end(), cat_.begin() + d);
    Apply(s->fc1, cat_.data(), hid_.data(), qin_.data(), observer_);
    Relu(hid_.data(), d);
    Apply(s->cmd, hid_.data(), cmd->data(), qin_.data(), observer_);
    Apply(s->opt, hid_.data(), opt->data(), qin_.data(), observer_);
  }
  for (int o = 0; o < kNumOptions; ++o) {
    option_logits_[o] = features.intent_logits[o] + opt_base_[o] + opt_arm_[o] + g * m.gate_w[o];
  }
  Softmax(option_logits_.data(), option_p_.data(), kNumOptions);
  for (int kk = 0; kk < k; ++kk) {
    for (int ch = 0; ch < kCommandSize; ++ch) {
      const float v = ch < 3 ? cmd_base_[kk * 3 + ch] : cmd_arm_[kk * 3 + ch - 3];
      commands_[kk * kCommandSize + ch] = v * c.command_scale[ch];
    }
  }
  if (!AllFinite(option_logits_.data(), kNumOptions) || !AllFinite(commands_.data(), commands_.size())) {
    return RunStatus::kNonFiniteOutput;
  }
  return RunStatus::kOk;
}

BranchFlops CountFlops(const ModelConfig& c) {
  const double d = c.feature_dim(), t = c.tokens(), k = c.action_chunk;
  BranchFlops f;
  double h = c.image_height, w = c.image_width;
  const double cin[4] = {4.0, double(c.channels()), 2.0 * c.channels(), 4.0 * c.channels()};
  const double cout[4] = {double(c.channels()), 2.0 * c.channels(), 4.0 * c.channels(), 4.0 * c.channels()};
  for (int i = 0; i < 4; ++i) {
    h /= 2;
    w /= 2;
    f.slow += 2.0 * cout[i] * cin[i] * 9 * h * w;
  }
  f.slow += 2.0 * t * 4 * c.channels() * d;  // token_proj
  f.slow += 2.0 * (d * d + kProprioSize * d + d * d + 3 * d * d + d * kNumOptions);
  if (c.has_sign_head() || c.variant == Variant::kPresence) f.slow += 2.0 * (d * d + d * c.sign_logits_size());
  f.fast += 2.0 * (kProprioSize * d + d * d);
  // Per stream as the contract writes it (q, k, v projections of all tokens, attention, fc1, heads).
  f.fast += 2 * (2.0 * (d * d + 2 * t * d * d + 2 * t * d + 2 * d * d + d * 3 * k + d * kNumOptions));
  return f;
}

}  // namespace seereach::policy
