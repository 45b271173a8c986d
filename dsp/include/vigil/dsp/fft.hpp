#pragma once
// The one small interface behind which the row FFTs live.
//
// Backend chosen at build time: kissfft (BSD-3-Clause, default, so the default
// build is permissively licensed) or FFTW3f (GPL-2+, -DVIGIL_WITH_FFTW=ON).
// docs/performance.md of this project has the measurements behind the choice.
#include <complex>
#include <memory>

namespace vigil::dsp {

// Real-to-complex FFT of a fixed length n (any n >= 2; even n is fastest), set up once (plans and
// twiddles are allocated in the constructor; transforms never allocate).
// Unnormalised, like FFTW: inverse(forward(x)) == n * x.
// Not thread-safe: one instance per thread.
class RealFft {
 public:
  explicit RealFft(int n);
  ~RealFft();
  RealFft(const RealFft&) = delete;
  RealFft& operator=(const RealFft&) = delete;
  RealFft(RealFft&&) noexcept;
  RealFft& operator=(RealFft&&) noexcept;

  int size() const { return n_; }
  // Number of complex bins of a real signal's spectrum: n/2 + 1.
  int bins() const { return n_ / 2 + 1; }

  // in: n real samples; out: bins() complex values.
  void forward(const float* in, std::complex<float>* out);
  // in: bins() complex values (Hermitian half spectrum); out: n real samples.
  void inverse(const std::complex<float>* in, float* out);

  // Name of the backend compiled in ("kissfft" or "fftw3f").
  static const char* backendName();

 private:
  struct Impl;
  int n_;
  std::unique_ptr<Impl> impl_;
};

}  // namespace vigil::dsp
