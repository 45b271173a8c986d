#include <gtest/gtest.h>

#include <cmath>
#include <complex>
#include <numbers>
#include <random>
#include <vector>

#include "vigil/dsp/fft.hpp"

using vigil::dsp::RealFft;

namespace {

// Direct O(n^2) DFT: the known answer.
std::vector<std::complex<double>> directDft(const std::vector<float>& x) {
  const std::size_t n = x.size();
  std::vector<std::complex<double>> out(n / 2 + 1);
  for (std::size_t k = 0; k < out.size(); ++k) {
    std::complex<double> acc{0.0, 0.0};
    for (std::size_t t = 0; t < n; ++t) {
      const double a = -2.0 * std::numbers::pi * static_cast<double>(k * t) / static_cast<double>(n);
      acc += static_cast<double>(x[t]) * std::complex<double>(std::cos(a), std::sin(a));
    }
    out[k] = acc;
  }
  return out;
}

class RealFftSizes : public ::testing::TestWithParam<int> {};

TEST_P(RealFftSizes, ForwardMatchesDirectDftAndInverseRoundTrips) {
  const int n = GetParam();
  std::mt19937 rng(42);
  std::uniform_real_distribution<float> dist(-1.0f, 1.0f);
  std::vector<float> x(static_cast<std::size_t>(n));
  for (auto& v : x) v = dist(rng);

  RealFft fft(n);
  ASSERT_EQ(fft.bins(), n / 2 + 1);
  std::vector<std::complex<float>> spectrum(static_cast<std::size_t>(fft.bins()));
  fft.forward(x.data(), spectrum.data());
  const auto expected = directDft(x);
  for (std::size_t k = 0; k < expected.size(); ++k) {
    EXPECT_NEAR(spectrum[k].real(), expected[k].real(), 1e-3 * n) << "bin " << k;
    EXPECT_NEAR(spectrum[k].imag(), expected[k].imag(), 1e-3 * n) << "bin " << k;
  }
  std::vector<float> back(static_cast<std::size_t>(n));
  fft.inverse(spectrum.data(), back.data());
  for (std::size_t t = 0; t < x.size(); ++t) EXPECT_NEAR(back[t] / static_cast<float>(n), x[t], 1e-4f);
}

INSTANTIATE_TEST_SUITE_P(NavigationAndOddSizes, RealFftSizes, ::testing::Values(8, 360, 720, 1024, 361, 45));

TEST(RealFft, RejectsTooShort) {
  EXPECT_THROW(RealFft(1), std::invalid_argument);
}

}  // namespace
