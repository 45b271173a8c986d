// BatchRealFft against the known answer (a direct double-precision DFT), for
// every radix path (2, 3, 4, 5 and a generic prime), batch remainders,
// strides, both SIMD widths, the kissfft RealFft, and no allocation in
// forward().
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <complex>
#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <numbers>
#include <random>
#include <stdexcept>
#include <tuple>
#include <vector>

#include "allocation_counter.hpp"
#include "vigil/dsp/batch_fft.hpp"
#include "vigil/dsp/fft.hpp"

namespace {

using vigil::dsp::BatchFftIsa;
using vigil::dsp::BatchRealFft;
using vigil::dsp::RealFft;

// Direct O(n^2) DFT in double: X[k] = sum_t x[t] e^{-2 pi i k t / n}, k <= n/2.
// The n roots of unity once, then indexed by k t mod n (which keeps the angle
// exact for large n): the same values as cos/sin per term, without n^2 of
// them (under qemu-user the n = 1024, 64-row cases took 30 s each).
std::vector<std::complex<double>> directDft(const float* x, int n) {
  const auto un = static_cast<std::size_t>(n);
  std::vector<std::complex<double>> root(un);
  for (std::size_t j = 0; j < un; ++j) {
    const double a = -2.0 * std::numbers::pi * static_cast<double>(j) / static_cast<double>(n);
    root[j] = std::complex<double>(std::cos(a), std::sin(a));
  }
  std::vector<std::complex<double>> out(un / 2 + 1);
  for (std::size_t k = 0; k < out.size(); ++k) {
    std::complex<double> acc{0.0, 0.0};
    for (std::size_t t = 0; t < un; ++t) acc += static_cast<double>(x[t]) * root[(k * t) % un];
    out[k] = acc;
  }
  return out;
}

std::vector<float> randomRows(int rows, std::size_t stride, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> dist(-1.0f, 1.0f);
  std::vector<float> x(static_cast<std::size_t>(rows) * stride);
  for (auto& v : x) v = dist(rng);
  return x;
}

// Largest error of one row's spectrum relative to the row's spectral scale
// sqrt(sum |X_k|^2 / bins) (= sqrt(n * energy / 2) roughly): float rounding
// is ~1e-7 of it per operation, so 1e-4 catches any wrong butterfly or twiddle.
double relativeError(const float* re, const float* im, const std::vector<std::complex<double>>& expected) {
  double scale = 0.0;
  for (const auto& e : expected) scale += std::norm(e);
  scale = std::sqrt(scale / static_cast<double>(expected.size()));
  double worst = 0.0;
  for (std::size_t k = 0; k < expected.size(); ++k) {
    const std::complex<double> got(re[k], im[k]);
    worst = std::max(worst, std::abs(got - expected[k]));
  }
  return worst / scale;
}

using Param = std::tuple<int, int, BatchFftIsa>;
class BatchRealFftSizes : public ::testing::TestWithParam<Param> {};

TEST_P(BatchRealFftSizes, MatchesDirectDft) {
  const auto [n, rows, isa] = GetParam();
  BatchRealFft fft(n, isa);
  ASSERT_EQ(fft.size(), n);
  ASSERT_EQ(fft.bins(), n / 2 + 1);
  const auto bins = static_cast<std::size_t>(fft.bins());
  const auto un = static_cast<std::size_t>(n);
  const std::vector<float> x = randomRows(rows, un, static_cast<unsigned>(n * 131 + rows));
  // Sentinels past the last row's bins: forward() must write exactly bins() values per row.
  std::vector<float> re(static_cast<std::size_t>(rows) * bins + 1, 12345.0f);
  std::vector<float> im(re.size(), 12345.0f);
  fft.forward(x.data(), un, rows, re.data(), im.data(), bins);
  for (int r = 0; r < rows; ++r) {
    const auto off = static_cast<std::size_t>(r);
    const auto expected = directDft(x.data() + off * un, n);
    EXPECT_LT(relativeError(re.data() + off * bins, im.data() + off * bins, expected), 1e-4)
        << "n " << n << " row " << r << " of " << rows << " lanes " << fft.lanes();
  }
  EXPECT_EQ(re.back(), 12345.0f);
  EXPECT_EQ(im.back(), 12345.0f);
}

// n/2 = 4, 8, 10, 12, 15, 180, 360, 512, 45, 7 (radix 7 = generic), and 2, 6 (single stages), 22 (radix 11).
INSTANTIATE_TEST_SUITE_P(SizesRowsAndWidths, BatchRealFftSizes,
                         ::testing::Combine(::testing::Values(8, 16, 20, 24, 30, 360, 720, 1024, 90, 14, 4,
                                                              12, 44),
                                            ::testing::Values(1, 3, 4, 5, 8, 9, 64),
                                            ::testing::Values(BatchFftIsa::Auto, BatchFftIsa::Baseline)));

TEST(BatchRealFft, StridedInputAndOutput) {
  const int n = 360;
  const int rows = 11;                 // a partial last batch in both widths
  const std::size_t in_stride = 377;   // not a multiple of the vector width either
  const std::size_t out_stride = 203;  // > bins() = 181
  const std::vector<float> x = randomRows(rows, in_stride, 7u);
  for (const auto isa : {BatchFftIsa::Auto, BatchFftIsa::Baseline}) {
    BatchRealFft fft(n, isa);
    const auto bins = static_cast<std::size_t>(fft.bins());
    std::vector<float> re(static_cast<std::size_t>(rows) * out_stride, -7.0f);
    std::vector<float> im(re.size(), -7.0f);
    fft.forward(x.data() + 1, in_stride, rows, re.data(), im.data(), out_stride);
    for (int r = 0; r < rows; ++r) {
      const auto off = static_cast<std::size_t>(r);
      const auto expected = directDft(x.data() + 1 + off * in_stride, n);
      EXPECT_LT(relativeError(re.data() + off * out_stride, im.data() + off * out_stride, expected), 1e-4)
          << "row " << r << " lanes " << fft.lanes();
      // The gap between a row's bins and the next row is left untouched.
      for (std::size_t k = bins; k < out_stride; ++k) {
        ASSERT_EQ(re[off * out_stride + k], -7.0f) << "row " << r << " k " << k;
        ASSERT_EQ(im[off * out_stride + k], -7.0f) << "row " << r << " k " << k;
      }
    }
  }
}

TEST(BatchRealFft, EqualsRealFftKissfft) {
  for (const int n : {360, 720, 90}) {
    const int rows = 13;
    const auto un = static_cast<std::size_t>(n);
    const std::vector<float> x = randomRows(rows, un, static_cast<unsigned>(n));
    BatchRealFft batch(n);
    RealFft single(n);
    const auto bins = static_cast<std::size_t>(batch.bins());
    ASSERT_EQ(batch.bins(), single.bins());
    std::vector<float> re(static_cast<std::size_t>(rows) * bins);
    std::vector<float> im(re.size());
    batch.forward(x.data(), un, rows, re.data(), im.data(), bins);
    std::vector<std::complex<float>> spectrum(bins);
    for (int r = 0; r < rows; ++r) {
      const auto off = static_cast<std::size_t>(r);
      single.forward(x.data() + off * un, spectrum.data());
      double scale = 0.0;
      for (const auto& c : spectrum) scale += std::norm(std::complex<double>(c));
      scale = std::sqrt(scale / static_cast<double>(bins));
      for (std::size_t k = 0; k < bins; ++k) {
        ASSERT_NEAR(re[off * bins + k], spectrum[k].real(), 1e-5 * scale)
            << "n " << n << " row " << r << " k " << k;
        ASSERT_NEAR(im[off * bins + k], spectrum[k].imag(), 1e-5 * scale)
            << "n " << n << " row " << r << " k " << k;
      }
    }
  }
}

TEST(BatchRealFft, KnownTonesLandInTheirBins) {
  // x[t] = cos(2 pi 5 t / n) + 0.5 sin(2 pi 17 t / n): X[5] = n/2, X[17] = -i n/4, rest 0.
  const int n = 720;
  const auto un = static_cast<std::size_t>(n);
  std::vector<float> x(un);
  for (std::size_t t = 0; t < un; ++t) {
    const double a = 2.0 * std::numbers::pi * static_cast<double>(t) / n;
    x[t] = static_cast<float>(std::cos(5.0 * a) + 0.5 * std::sin(17.0 * a));
  }
  BatchRealFft fft(n);
  const auto bins = static_cast<std::size_t>(fft.bins());
  std::vector<float> re(bins);
  std::vector<float> im(bins);
  fft.forward(x.data(), un, 1, re.data(), im.data(), bins);
  for (std::size_t k = 0; k < bins; ++k) {
    const double want_re = k == 5 ? n / 2.0 : 0.0;
    const double want_im = k == 17 ? -n / 4.0 : 0.0;
    EXPECT_NEAR(re[k], want_re, 1e-3) << k;
    EXPECT_NEAR(im[k], want_im, 1e-3) << k;
  }
}

TEST(BatchRealFft, ZeroRowsWritesNothing) {
  BatchRealFft fft(16);
  float re = 3.0f;
  float im = 4.0f;
  fft.forward(nullptr, 16, 0, &re, &im, 9);
  EXPECT_EQ(re, 3.0f);
  EXPECT_EQ(im, 4.0f);
}

TEST(BatchRealFft, RejectsOddOrTooShortLengths) {
  EXPECT_THROW(BatchRealFft(2), std::invalid_argument);
  EXPECT_THROW(BatchRealFft(0), std::invalid_argument);
  EXPECT_THROW(BatchRealFft(15), std::invalid_argument);
  EXPECT_NO_THROW(BatchRealFft(4));
}

TEST(BatchRealFft, ForwardDoesNotAllocate) {
  for (const auto isa : {BatchFftIsa::Auto, BatchFftIsa::Baseline}) {
    for (const int n : {360, 14}) {  // 14: the generic-radix path uses its scratch too
      const int rows = 64;
      const auto un = static_cast<std::size_t>(n);
      const std::vector<float> x = randomRows(rows, un, 3u);
      BatchRealFft fft(n, isa);
      const auto bins = static_cast<std::size_t>(fft.bins());
      std::vector<float> re(static_cast<std::size_t>(rows) * bins);
      std::vector<float> im(re.size());
      std::uint64_t allocations = 0;
      {
        vigil::test::AllocationScope scope;
        for (int i = 0; i < 3; ++i) fft.forward(x.data(), un, rows, re.data(), im.data(), bins);
        allocations = scope.count();
      }
      EXPECT_EQ(allocations, 0u) << "n " << n << " lanes " << fft.lanes();
      // The scope must be able to see an allocation at all (volatile: the
      // compiler may not elide the malloc/free pair).
      std::uint64_t control = 0;
      {
        vigil::test::AllocationScope scope;
        void* volatile p = std::malloc(64);
        std::free(p);
        control = scope.count();
      }
      EXPECT_GE(control, 1u);
    }
  }
}

}  // namespace
