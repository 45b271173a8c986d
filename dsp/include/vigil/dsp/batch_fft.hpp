#pragma once
// Batched real FFT of many rows of the same length: the per-frame row FFTs of
// the navigation step (every row of an H x W panorama, W/2+1 bins each).
//
// Why our own: kissfft, Eigen's FFT and cv::dft transform one row at a time
// and measure 3-4x slower than FFTW for 64 rows of 360; FFTW is GPL and not
// allowed in the default build. Transforming a batch of 4 or 8 rows at once
// with the rows as the SIMD lanes runs the very same butterflies on every
// lane, so the code vectorises with no shuffles inside the FFT itself.
// tests/bench/bench_fft.cpp measures it against RealFft (kissfft).
//
// Method (batch_fft.cpp has the details): a real FFT of even length n is a
// complex FFT of length n/2 on z[t] = x[2t] + i x[2t+1] followed by a
// split/post-twiddle pass; the complex FFT is a mixed-radix Stockham autosort
// (radix 2, 3, 4, 5 hand-written, any other prime factor by a generic O(p^2)
// butterfly).
#include <cstddef>
#include <vector>

namespace vigil::dsp {

// Which SIMD width forward() uses. Auto: 8 lanes (AVX2+FMA) when the CPU has
// them on an x86-64 GCC build, otherwise 4 lanes (SSE2 / NEON / scalar).
// Baseline forces the 4-lane code, so that tests can check both paths.
enum class BatchFftIsa { Auto, Baseline };

namespace detail {
// One Stockham stage (see batch_fft.cpp): radix p, stride s = product of the
// radices before it, m = remaining length / p; twiddles at `twiddles` in the
// twiddle table, generic-radix roots at `roots` in the roots table.
struct BatchFftStage {
  int radix;
  int stride;
  int m;
  std::size_t twiddles;
  std::size_t roots;
};
}  // namespace detail

// Forward real-to-complex FFT of a fixed even length n >= 4, for any number
// of rows per call. Unnormalised, same convention as FFTW and kissfft:
// X[k] = sum_t x[t] e^{-2 pi i k t / n}, k = 0 .. n/2.
// Everything is allocated in the constructor; forward() never allocates.
// Not thread-safe (one scratch per instance): one instance per thread.
class BatchRealFft {
 public:
  explicit BatchRealFft(int n, BatchFftIsa isa = BatchFftIsa::Auto);
  // The scratch is aligned by an offset into its own buffer, which a copy
  // would not preserve; moves keep the buffer.
  BatchRealFft(const BatchRealFft&) = delete;
  BatchRealFft& operator=(const BatchRealFft&) = delete;
  BatchRealFft(BatchRealFft&&) noexcept = default;
  BatchRealFft& operator=(BatchRealFft&&) noexcept = default;

  int size() const { return n_; }
  // Number of complex bins of a real signal's spectrum: n/2 + 1.
  int bins() const { return n_ / 2 + 1; }
  // Rows transformed together (SIMD lanes): 4 or 8.
  int lanes() const { return lanes_; }

  // Row r of the input starts at in + r * in_stride (n floats); its spectrum
  // is written in split layout to out_re + r * out_stride and
  // out_im + r * out_stride, bins() floats each. Strides are in floats.
  // Input and output must not overlap.
  void forward(const float* in, std::size_t in_stride, int rows, float* out_re, float* out_im,
               std::size_t out_stride);

 private:
  int n_;
  int lanes_;
  int max_generic_radix_ = 0;
  std::vector<detail::BatchFftStage> stages_;
  std::vector<float> twiddles_;     // interleaved re, im; per stage [j][k-1]
  std::vector<float> roots_;        // generic radices: cos, sin of 2 pi r / p
  std::vector<float> post_;         // interleaved 0.5 e^{-2 pi i k / n}, k = 0 .. n/2
  std::vector<float> zeros_;        // padding row for the lanes of a last, partial batch
  std::vector<float> scratch_;      // two ping-pong buffers + generic temporaries, over-allocated
  std::size_t scratch_offset_ = 0;  // first aligned float of scratch_
};

}  // namespace vigil::dsp
