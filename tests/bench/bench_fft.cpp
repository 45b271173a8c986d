// The per-frame row FFTs of the navigation step: BatchRealFft (rows as SIMD
// lanes) against RealFft (kissfft) one row at a time, for the panorama sizes
// that matter, W x H = 360 x 64 and 720 x 128 (n = W samples, H rows).
// Compare the two within one run (the machine is shared):
//   bench_fft --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <complex>
#include <cstddef>
#include <random>
#include <vector>

#include "vigil/dsp/batch_fft.hpp"
#include "vigil/dsp/fft.hpp"

namespace {

using vigil::dsp::BatchFftIsa;
using vigil::dsp::BatchRealFft;
using vigil::dsp::RealFft;

std::vector<float> panorama(int width, int height) {
  std::mt19937 rng(1);
  std::normal_distribution<float> dist(0.0f, 1.0f);  // patch-normalised: zero mean, unit variance
  std::vector<float> x(static_cast<std::size_t>(width) * static_cast<std::size_t>(height));
  for (auto& v : x) v = dist(rng);
  return x;
}

void batchFft(benchmark::State& state, BatchFftIsa isa) {
  const auto width = static_cast<int>(state.range(0));
  const auto height = static_cast<int>(state.range(1));
  const std::vector<float> x = panorama(width, height);
  BatchRealFft fft(width, isa);
  const auto bins = static_cast<std::size_t>(fft.bins());
  std::vector<float> re(static_cast<std::size_t>(height) * bins);
  std::vector<float> im(re.size());
  for (auto _ : state) {
    fft.forward(x.data(), static_cast<std::size_t>(width), height, re.data(), im.data(), bins);
    benchmark::DoNotOptimize(re.data());
    benchmark::DoNotOptimize(im.data());
    benchmark::ClobberMemory();
  }
  state.counters["lanes"] = fft.lanes();
  state.SetItemsProcessed(state.iterations() * height);
}

void BM_BatchRealFft(benchmark::State& state) {
  batchFft(state, BatchFftIsa::Auto);
}
void BM_BatchRealFftBaseline(benchmark::State& state) {
  batchFft(state, BatchFftIsa::Baseline);
}

void BM_RealFftRowByRow(benchmark::State& state) {
  const auto width = static_cast<int>(state.range(0));
  const auto height = static_cast<int>(state.range(1));
  const std::vector<float> x = panorama(width, height);
  RealFft fft(width);
  const auto bins = static_cast<std::size_t>(fft.bins());
  std::vector<std::complex<float>> out(static_cast<std::size_t>(height) * bins);
  for (auto _ : state) {
    for (int r = 0; r < height; ++r) {
      const auto row = static_cast<std::size_t>(r);
      fft.forward(x.data() + row * static_cast<std::size_t>(width), out.data() + row * bins);
    }
    benchmark::DoNotOptimize(out.data());
    benchmark::ClobberMemory();
  }
  state.SetItemsProcessed(state.iterations() * height);
}

// Args: {W (FFT length), H (rows)}.
BENCHMARK(BM_RealFftRowByRow)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BatchRealFft)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_BatchRealFftBaseline)->Args({360, 64})->Args({720, 128})->Unit(benchmark::kMicrosecond);

}  // namespace

BENCHMARK_MAIN();
