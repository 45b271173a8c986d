#include "vigil/dsp/batch_fft.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <numbers>
#include <stdexcept>
#include <string>

// Layout of one batch: the complex sequence of B rows is stored as N elements
// Cx{re, im}, each a B-lane vector (lane b = row b of the batch). Every FFT
// operation is then an element-wise vector operation on whole elements, the
// same for every lane, so GCC/Clang vector extensions compile it to SSE2,
// AVX2 or NEON (or scalar code) with no intrinsics and no shuffles; shuffles
// are needed only to transpose rows into lanes on the way in and back out.
//
// The 8-lane (AVX2+FMA) copy is compiled from the same templates inside one
// function with __attribute__((target("avx2,fma"))): the templates are
// always_inline, so they are compiled for the caller's target there, and
// forward() picks the copy at run time (__builtin_cpu_supports). This is used
// instead of target_clones because the two copies need different vector types
// (4 vs 8 lanes), not just different instructions.
#if defined(__x86_64__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
#define VIGIL_BATCH_FFT_AVX2 1
#else
#define VIGIL_BATCH_FFT_AVX2 0
#endif

// The 8-lane helpers take and return 32-byte vectors by value while being
// compiled for the baseline target, which GCC flags as an ABI change
// (-Wpsabi). They are always_inline and only ever inlined into
// forwardAvx2(), so no call with that ABI exists. (Not popped: GCC reports
// it at the end of the translation unit.)
#pragma GCC diagnostic ignored "-Wpsabi"

namespace vigil::dsp {

namespace {

using V4 = float __attribute__((vector_size(16)));
#if VIGIL_BATCH_FFT_AVX2
using V8 = float __attribute__((vector_size(32)));
#endif
constexpr std::size_t kMaxLanes = 8;
// Floats per element of the widest type: the scratch layout is the same for both widths.
constexpr std::size_t kElementFloats = 2 * kMaxLanes;

template <class V>
constexpr int kLanesOf = static_cast<int>(sizeof(V) / sizeof(float));

template <class V>
struct Cx {
  V re;
  V im;
};

// Everything the kernels need, as plain pointers (built by forward()).
struct Plan {
  int half;  // N = n / 2, the complex length
  const detail::BatchFftStage* stages;
  std::size_t num_stages;
  const float* twiddles;
  const float* roots;
  const float* post;
  const float* zeros;
  float* scratch;
};

#define VIGIL_ALWAYS_INLINE [[gnu::always_inline]] inline

// ---------------------------------------------------------------------------
// Lane shuffles for the row <-> lane transposes.

// In-place transpose of an L x L block (r[i] lane j -> r[j] lane i).
VIGIL_ALWAYS_INLINE void transpose(V4 (&r)[4]) {
  // The _MM_TRANSPOSE4_PS pattern: two rounds of unpacklo/unpackhi.
  const V4 t0 = __builtin_shufflevector(r[0], r[1], 0, 4, 1, 5);
  const V4 t1 = __builtin_shufflevector(r[0], r[1], 2, 6, 3, 7);
  const V4 t2 = __builtin_shufflevector(r[2], r[3], 0, 4, 1, 5);
  const V4 t3 = __builtin_shufflevector(r[2], r[3], 2, 6, 3, 7);
  r[0] = __builtin_shufflevector(t0, t2, 0, 1, 4, 5);
  r[1] = __builtin_shufflevector(t0, t2, 2, 3, 6, 7);
  r[2] = __builtin_shufflevector(t1, t3, 0, 1, 4, 5);
  r[3] = __builtin_shufflevector(t1, t3, 2, 3, 6, 7);
}

#if VIGIL_BATCH_FFT_AVX2
VIGIL_ALWAYS_INLINE void transpose(V8 (&r)[8]) {
  // The usual AVX 8x8 pattern: in-lane unpacklo/hi, in-lane shufps, then
  // exchange of 128-bit halves (vperm2f128); 24 single-instruction shuffles.
  V8 t[8];
  for (int i = 0; i < 4; ++i) {
    t[2 * i] = __builtin_shufflevector(r[2 * i], r[2 * i + 1], 0, 8, 1, 9, 4, 12, 5, 13);
    t[2 * i + 1] = __builtin_shufflevector(r[2 * i], r[2 * i + 1], 2, 10, 3, 11, 6, 14, 7, 15);
  }
  V8 u[8];
  for (int h = 0; h < 2; ++h) {
    const int b = 4 * h;
    u[b + 0] = __builtin_shufflevector(t[b + 0], t[b + 2], 0, 1, 8, 9, 4, 5, 12, 13);
    u[b + 1] = __builtin_shufflevector(t[b + 0], t[b + 2], 2, 3, 10, 11, 6, 7, 14, 15);
    u[b + 2] = __builtin_shufflevector(t[b + 1], t[b + 3], 0, 1, 8, 9, 4, 5, 12, 13);
    u[b + 3] = __builtin_shufflevector(t[b + 1], t[b + 3], 2, 3, 10, 11, 6, 7, 14, 15);
  }
  for (int i = 0; i < 4; ++i) {
    r[i] = __builtin_shufflevector(u[i], u[i + 4], 0, 1, 2, 3, 8, 9, 10, 11);
    r[i + 4] = __builtin_shufflevector(u[i], u[i + 4], 4, 5, 6, 7, 12, 13, 14, 15);
  }
}
#endif

template <class V>
VIGIL_ALWAYS_INLINE V loadU(const float* p) {
  V v;
  std::memcpy(&v, p, sizeof(V));
  return v;
}

template <class V>
VIGIL_ALWAYS_INLINE void storeU(float* p, const V& v) {
  std::memcpy(p, &v, sizeof(V));
}

// ---------------------------------------------------------------------------
// Complex arithmetic on lane vectors.

template <class V>
VIGIL_ALWAYS_INLINE Cx<V> operator+(const Cx<V>& a, const Cx<V>& b) {
  return {a.re + b.re, a.im + b.im};
}
template <class V>
VIGIL_ALWAYS_INLINE Cx<V> operator-(const Cx<V>& a, const Cx<V>& b) {
  return {a.re - b.re, a.im - b.im};
}
// a * (wr + i wi), with a scalar (broadcast) twiddle.
template <class V>
VIGIL_ALWAYS_INLINE Cx<V> mulScalar(const Cx<V>& a, float wr, float wi) {
  return {a.re * wr - a.im * wi, a.re * wi + a.im * wr};
}
// -i * a
template <class V>
VIGIL_ALWAYS_INLINE Cx<V> mulMinusI(const Cx<V>& a) {
  return {a.im, -a.re};
}

// ---------------------------------------------------------------------------
// DFT_p butterflies, forward sign: b_k = sum_r a_r w^{rk}, w = e^{-2 pi i / p}.

template <class V, std::size_t P>
VIGIL_ALWAYS_INLINE void butterfly(Cx<V> (&a)[P], Cx<V> (&b)[P]) {
  if constexpr (P == 2) {
    b[0] = a[0] + a[1];
    b[1] = a[0] - a[1];
  } else if constexpr (P == 3) {
    // c = cos(2 pi/3) = -1/2, s = sin(2 pi/3): b1,2 = a0 + c (a1 + a2) -/+ i s (a1 - a2).
    constexpr float kS = 0.866025403784438646763723170752936183f;
    const Cx<V> t1 = a[1] + a[2];
    const Cx<V> t2 = a[1] - a[2];
    b[0] = a[0] + t1;
    const Cx<V> m{a[0].re - 0.5f * t1.re, a[0].im - 0.5f * t1.im};
    const Cx<V> n{kS * t2.im, -kS * t2.re};  // -i s t2
    b[1] = m + n;
    b[2] = m - n;
  } else if constexpr (P == 4) {
    const Cx<V> t0 = a[0] + a[2];
    const Cx<V> t1 = a[0] - a[2];
    const Cx<V> t2 = a[1] + a[3];
    const Cx<V> t3 = mulMinusI(a[1] - a[3]);
    b[0] = t0 + t2;
    b[2] = t0 - t2;
    b[1] = t1 + t3;
    b[3] = t1 - t3;
  } else {
    static_assert(P == 5);
    // The standard 4-constant form: c1 = cos(2 pi/5), c2 = cos(4 pi/5),
    // s1 = sin(2 pi/5), s2 = sin(4 pi/5); t1 = a1 + a4, t2 = a2 + a3,
    // t3 = a1 - a4, t4 = a2 - a3;
    // b1,4 = a0 + c1 t1 + c2 t2 -/+ i (s1 t3 + s2 t4),
    // b2,3 = a0 + c2 t1 + c1 t2 -/+ i (s2 t3 - s1 t4).
    constexpr float kC1 = 0.309016994374947424102293417182819059f;
    constexpr float kC2 = -0.809016994374947424102293417182819059f;
    constexpr float kS1 = 0.951056516295153572116439333379382143f;
    constexpr float kS2 = 0.587785252292473129168705954639072769f;
    const Cx<V> t1 = a[1] + a[4];
    const Cx<V> t2 = a[2] + a[3];
    const Cx<V> t3 = a[1] - a[4];
    const Cx<V> t4 = a[2] - a[3];
    b[0] = a[0] + t1 + t2;
    const Cx<V> m1{a[0].re + kC1 * t1.re + kC2 * t2.re, a[0].im + kC1 * t1.im + kC2 * t2.im};
    const Cx<V> m2{a[0].re + kC2 * t1.re + kC1 * t2.re, a[0].im + kC2 * t1.im + kC1 * t2.im};
    // -i (s1 t3 + s2 t4) and -i (s2 t3 - s1 t4)
    const Cx<V> n1{kS1 * t3.im + kS2 * t4.im, -(kS1 * t3.re + kS2 * t4.re)};
    const Cx<V> n2{kS2 * t3.im - kS1 * t4.im, -(kS2 * t3.re - kS1 * t4.re)};
    b[1] = m1 + n1;
    b[4] = m1 - n1;
    b[2] = m2 + n2;
    b[3] = m2 - n2;
  }
}

// ---------------------------------------------------------------------------
// One Stockham autosort stage (decimation in frequency; the radix-p
// generalisation of the self-sorting formulation in Van Loan, "Computational
// Frameworks for the FFT", 1.7, as in OTFFT's fft0): for the current
// sub-length L = p m and stride s (the product of the radices already done),
//   y[q + s (p j + k)] = w_L^{jk} * sum_r x[q + s (j + r m)] w_p^{rk},
//   j < m, q < s, k < p.
// Sub-problem q' = q + s k of length m, stride s p, then holds the DFT
// outputs X[q' + s p k2], so after the last stage (m = 1) the data are in
// natural order with no bit reversal. Ping-pong between two buffers.
// j = 0 has unit twiddles (and is the whole stage when m = 1).

template <class V, std::size_t P, bool kTwiddle>
VIGIL_ALWAYS_INLINE void stageColumn(const Cx<V>* __restrict in, Cx<V>* __restrict out, std::size_t s,
                                     std::size_t sm, const float* tw) {
  float wr[P];
  float wi[P];
  if constexpr (kTwiddle) {
    for (std::size_t k = 1; k < P; ++k) {
      wr[k] = tw[2 * (k - 1)];
      wi[k] = tw[2 * (k - 1) + 1];
    }
  }
  for (std::size_t q = 0; q < s; ++q) {
    Cx<V> a[P];
    for (std::size_t r = 0; r < P; ++r) a[r] = in[q + r * sm];
    Cx<V> b[P];
    butterfly<V, P>(a, b);
    out[q] = b[0];
    for (std::size_t k = 1; k < P; ++k) {
      const std::size_t o = q + k * s;
      if constexpr (kTwiddle) {
        out[o] = mulScalar(b[k], wr[k], wi[k]);
      } else {
        out[o] = b[k];
      }
    }
  }
}

template <class V, std::size_t P>
VIGIL_ALWAYS_INLINE void radixStage(const Cx<V>* __restrict x, Cx<V>* __restrict y,
                                    const detail::BatchFftStage& st, const float* twiddles) {
  const auto s = static_cast<std::size_t>(st.stride);
  const auto m = static_cast<std::size_t>(st.m);
  const std::size_t sm = s * m;
  stageColumn<V, P, false>(x, y, s, sm, nullptr);
  const float* tw = twiddles + st.twiddles;
  for (std::size_t j = 1; j < m; ++j) {
    stageColumn<V, P, true>(x + s * j, y + s * P * j, s, sm, tw + 2 * (P - 1) * j);
  }
}

// Any other prime factor p: direct O(p^2) DFT_p per butterfly, roots w_p^r
// from the table (index r k mod p), temporaries in the scratch.
template <class V>
VIGIL_ALWAYS_INLINE void genericStage(const Cx<V>* __restrict x, Cx<V>* __restrict y,
                                      const detail::BatchFftStage& st, const float* twiddles,
                                      const float* roots, Cx<V>* __restrict tmp) {
  const auto p = static_cast<std::size_t>(st.radix);
  const auto s = static_cast<std::size_t>(st.stride);
  const auto m = static_cast<std::size_t>(st.m);
  const float* cs = roots + st.roots;  // cs[2r] = cos(2 pi r/p), cs[2r+1] = sin(2 pi r/p)
  const float* tw = twiddles + st.twiddles;
  for (std::size_t j = 0; j < m; ++j) {
    for (std::size_t q = 0; q < s; ++q) {
      for (std::size_t r = 0; r < p; ++r) tmp[r] = x[q + s * (j + r * m)];
      for (std::size_t k = 0; k < p; ++k) {
        Cx<V> acc = tmp[0];
        std::size_t idx = 0;
        for (std::size_t r = 1; r < p; ++r) {
          idx += k;
          if (idx >= p) idx -= p;
          // tmp[r] * e^{-2 pi i idx / p}
          acc = acc + mulScalar(tmp[r], cs[2 * idx], -cs[2 * idx + 1]);
        }
        if (k > 0 && j > 0) {
          const float* w = tw + 2 * ((p - 1) * j + (k - 1));
          acc = mulScalar(acc, w[0], w[1]);
        }
        y[q + s * (p * j + k)] = acc;
      }
    }
  }
}

// ---------------------------------------------------------------------------
// In: z[t] = x[2t] + i x[2t+1] of each row, transposed into lanes. An L x L
// transpose of L floats from each of the L rows yields, lane-wise, the
// columns re(t), im(t), re(t+1), ... directly: the complex interleaving of
// a row becomes the element order, so no separate even/odd split is needed.

template <class V>
VIGIL_ALWAYS_INLINE void pack(const float* const* rows, std::size_t half, Cx<V>* __restrict z) {
  constexpr auto kL = static_cast<std::size_t>(kLanesOf<V>);
  constexpr std::size_t kPoints = kL / 2;  // complex points per transposed block
  std::size_t t = 0;
  for (; t + kPoints <= half; t += kPoints) {
    V v[kL];
    for (std::size_t b = 0; b < kL; ++b) v[b] = loadU<V>(rows[b] + 2 * t);
    transpose(v);
    for (std::size_t i = 0; i < kPoints; ++i) z[t + i] = {v[2 * i], v[2 * i + 1]};
  }
  for (; t < half; ++t) {
    for (std::size_t b = 0; b < kL; ++b) {
      z[t].re[b] = rows[b][2 * t];
      z[t].im[b] = rows[b][2 * t + 1];
    }
  }
}

// Out: the real-FFT split. With Z = FFT_N(z), Z[N] = Z[0]:
//   X[k] = (Z[k] + conj Z[N-k]) / 2 + e^{-2 pi i k/n} (-i) (Z[k] - conj Z[N-k]) / 2,
// k = 0 .. N; post = 0.5 e^{-2 pi i k/n}. Computed for L consecutive bins
// at once and transposed back from lanes into rows.
template <class V>
VIGIL_ALWAYS_INLINE Cx<V> splitBin(const Cx<V>* z, std::size_t half, std::size_t k, const float* post) {
  const Cx<V> zk = z[k == half ? 0 : k];
  const Cx<V> zn = z[k == 0 ? 0 : half - k];
  const V sum_re = zk.re + zn.re;   // a + c
  const V diff_im = zk.im - zn.im;  // b - d
  const V f_re = zk.im + zn.im;     // -i (Z[k] - conj Z[N-k]) = (b + d) + i (c - a)
  const V f_im = zn.re - zk.re;
  const float wr = post[2 * k];
  const float wi = post[2 * k + 1];
  return {0.5f * sum_re + wr * f_re - wi * f_im, 0.5f * diff_im + wr * f_im + wi * f_re};
}

template <class V>
VIGIL_ALWAYS_INLINE void unpack(const Cx<V>* __restrict z, std::size_t half, const float* post, float* out_re,
                                float* out_im, std::size_t out_stride, std::size_t valid) {
  constexpr auto kL = static_cast<std::size_t>(kLanesOf<V>);
  const std::size_t bins = half + 1;
  std::size_t k0 = 0;
  for (; k0 + kL <= bins; k0 += kL) {
    V re[kL];
    V im[kL];
    for (std::size_t i = 0; i < kL; ++i) {
      const Cx<V> x = splitBin(z, half, k0 + i, post);
      re[i] = x.re;
      im[i] = x.im;
    }
    transpose(re);
    transpose(im);
    for (std::size_t b = 0; b < valid; ++b) {
      storeU(out_re + b * out_stride + k0, re[b]);
      storeU(out_im + b * out_stride + k0, im[b]);
    }
  }
  for (; k0 < bins; ++k0) {
    const Cx<V> x = splitBin(z, half, k0, post);
    for (std::size_t b = 0; b < valid; ++b) {
      out_re[b * out_stride + k0] = x.re[b];
      out_im[b * out_stride + k0] = x.im[b];
    }
  }
}

// ---------------------------------------------------------------------------

template <class V>
VIGIL_ALWAYS_INLINE void forwardBatches(const Plan& plan, const float* in, std::size_t in_stride, int rows,
                                        float* out_re, float* out_im, std::size_t out_stride) {
  constexpr auto kL = static_cast<std::size_t>(kLanesOf<V>);
  const auto half = static_cast<std::size_t>(plan.half);
  Cx<V>* buf[2] = {static_cast<Cx<V>*>(static_cast<void*>(plan.scratch)),
                   static_cast<Cx<V>*>(static_cast<void*>(plan.scratch + half * kElementFloats))};
  Cx<V>* tmp = static_cast<Cx<V>*>(static_cast<void*>(plan.scratch + 2 * half * kElementFloats));
  const auto total = static_cast<std::size_t>(rows);
  for (std::size_t r0 = 0; r0 < total; r0 += kL) {
    const std::size_t valid = std::min(kL, total - r0);
    const float* row_ptr[kL];
    for (std::size_t b = 0; b < kL; ++b) row_ptr[b] = b < valid ? in + (r0 + b) * in_stride : plan.zeros;
    pack<V>(row_ptr, half, buf[0]);
    for (std::size_t i = 0; i < plan.num_stages; ++i) {
      const Cx<V>* x = buf[i % 2];
      Cx<V>* y = buf[(i + 1) % 2];
      const detail::BatchFftStage& st = plan.stages[i];
      switch (st.radix) {
        case 2:
          radixStage<V, 2>(x, y, st, plan.twiddles);
          break;
        case 3:
          radixStage<V, 3>(x, y, st, plan.twiddles);
          break;
        case 4:
          radixStage<V, 4>(x, y, st, plan.twiddles);
          break;
        case 5:
          radixStage<V, 5>(x, y, st, plan.twiddles);
          break;
        default:
          genericStage<V>(x, y, st, plan.twiddles, plan.roots, tmp);
          break;
      }
    }
    const std::size_t row_offset = r0 * out_stride;
    unpack<V>(buf[plan.num_stages % 2], half, plan.post, out_re + row_offset, out_im + row_offset, out_stride,
              valid);
  }
}

void forwardBaseline(const Plan& plan, const float* in, std::size_t in_stride, int rows, float* out_re,
                     float* out_im, std::size_t out_stride) {
  forwardBatches<V4>(plan, in, in_stride, rows, out_re, out_im, out_stride);
}

#if VIGIL_BATCH_FFT_AVX2
__attribute__((target("avx2,fma"))) void forwardAvx2(const Plan& plan, const float* in, std::size_t in_stride,
                                                     int rows, float* out_re, float* out_im,
                                                     std::size_t out_stride) {
  forwardBatches<V8>(plan, in, in_stride, rows, out_re, out_im, out_stride);
}

bool cpuHasAvx2Fma() {
  __builtin_cpu_init();
  return __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
}
#endif

// Radices of N in stage order: 4s first (fewest passes), then 2, 3, 5, then
// any other primes.
std::vector<int> factorise(int n) {
  std::vector<int> radices;
  while (n % 4 == 0) {
    radices.push_back(4);
    n /= 4;
  }
  for (int p : {2, 3, 5}) {
    while (n % p == 0) {
      radices.push_back(p);
      n /= p;
    }
  }
  for (int p = 7; n > 1; p += 2) {
    while (n % p == 0) {
      radices.push_back(p);
      n /= p;
    }
    if (p * p > n && n > 1) {
      radices.push_back(n);
      n = 1;
    }
  }
  return radices;
}

}  // namespace

BatchRealFft::BatchRealFft(int n, BatchFftIsa isa) : n_(n), lanes_(4) {
  if (n < 4 || n % 2 != 0) {
    throw std::invalid_argument("BatchRealFft: length must be even and >= 4, got " + std::to_string(n));
  }
#if VIGIL_BATCH_FFT_AVX2
  if (isa == BatchFftIsa::Auto && cpuHasAvx2Fma()) lanes_ = 8;
#else
  (void)isa;
#endif
  const int half = n / 2;
  const double two_pi = 2.0 * std::numbers::pi;

  // Stages and their twiddles w_L^{jk} = e^{-2 pi i j k / L}, L = p m the
  // sub-length of the stage, j = 0 .. m-1, k = 1 .. p-1.
  int length = half;
  int stride = 1;
  for (int p : factorise(half)) {
    const int m = length / p;
    detail::BatchFftStage st{p, stride, m, twiddles_.size(), roots_.size()};
    for (int j = 0; j < m; ++j) {
      for (int k = 1; k < p; ++k) {
        const double a =
            -two_pi * static_cast<double>(j) * static_cast<double>(k) / static_cast<double>(length);
        twiddles_.push_back(static_cast<float>(std::cos(a)));
        twiddles_.push_back(static_cast<float>(std::sin(a)));
      }
    }
    if (p > 5) {
      for (int r = 0; r < p; ++r) {
        const double a = two_pi * static_cast<double>(r) / static_cast<double>(p);
        roots_.push_back(static_cast<float>(std::cos(a)));
        roots_.push_back(static_cast<float>(std::sin(a)));
      }
      max_generic_radix_ = std::max(max_generic_radix_, p);
    }
    stages_.push_back(st);
    length = m;
    stride *= p;
  }

  for (int k = 0; k <= half; ++k) {
    const double a = -two_pi * static_cast<double>(k) / static_cast<double>(n);
    post_.push_back(static_cast<float>(0.5 * std::cos(a)));
    post_.push_back(static_cast<float>(0.5 * std::sin(a)));
  }
  zeros_.assign(static_cast<std::size_t>(n), 0.0f);

  // Two ping-pong buffers of N elements and max_generic_radix_ temporaries,
  // each element 2 x 8 floats (also used, half-filled, by the 4-lane code),
  // aligned to 32 bytes for the vector loads and stores.
  constexpr std::size_t kAlignFloats = 32 / sizeof(float);
  const std::size_t elements =
      2 * static_cast<std::size_t>(half) + static_cast<std::size_t>(max_generic_radix_);
  scratch_.assign(elements * kElementFloats + kAlignFloats, 0.0f);
  void* start = scratch_.data();
  std::size_t space = scratch_.size() * sizeof(float);
  if (std::align(32, elements * kElementFloats * sizeof(float), start, space) == nullptr)
    throw std::bad_alloc();
  scratch_offset_ = static_cast<std::size_t>(static_cast<float*>(start) - scratch_.data());
}

void BatchRealFft::forward(const float* in, std::size_t in_stride, int rows, float* out_re, float* out_im,
                           std::size_t out_stride) {
  if (rows <= 0) return;
  const Plan plan{n_ / 2,        stages_.data(), stages_.size(), twiddles_.data(),
                  roots_.data(), post_.data(),   zeros_.data(),  scratch_.data() + scratch_offset_};
#if VIGIL_BATCH_FFT_AVX2
  if (lanes_ == 8) {
    forwardAvx2(plan, in, in_stride, rows, out_re, out_im, out_stride);
    return;
  }
#endif
  forwardBaseline(plan, in, in_stride, rows, out_re, out_im, out_stride);
}

}  // namespace vigil::dsp
