#include "vigil/dsp/fft.hpp"

#include <stdexcept>
#include <string>

#if defined(VIGIL_FFT_BACKEND_FFTW)
#include <fftw3.h>
#else
#include <kissfft/kiss_fftr.h>
#endif

namespace vigil::dsp {

#if defined(VIGIL_FFT_BACKEND_FFTW)

// FFTW3f: plans made once with FFTW_UNALIGNED so that any buffers may be
// passed to the new-array execute functions.
struct RealFft::Impl {
  fftwf_plan forward = nullptr;
  fftwf_plan inverse = nullptr;
  ~Impl() {
    if (forward != nullptr) fftwf_destroy_plan(forward);
    if (inverse != nullptr) fftwf_destroy_plan(inverse);
  }
};

RealFft::RealFft(int n) : n_(n), impl_(std::make_unique<Impl>()) {
  if (n < 2 || n % 2 != 0) throw std::invalid_argument("RealFft: length must be even and >= 2, got " + std::to_string(n));
  float* in = fftwf_alloc_real(static_cast<std::size_t>(n));
  fftwf_complex* out = fftwf_alloc_complex(static_cast<std::size_t>(n / 2 + 1));
  const unsigned flags = FFTW_MEASURE | FFTW_UNALIGNED;
  impl_->forward = fftwf_plan_dft_r2c_1d(n, in, out, flags);
  impl_->inverse = fftwf_plan_dft_c2r_1d(n, out, in, flags | FFTW_DESTROY_INPUT);
  fftwf_free(in);
  fftwf_free(out);
}

void RealFft::forward(const float* in, std::complex<float>* out) {
  fftwf_execute_dft_r2c(impl_->forward, const_cast<float*>(in), reinterpret_cast<fftwf_complex*>(out));  // NOLINT
}

void RealFft::inverse(const std::complex<float>* in, float* out) {
  // c2r destroys its input: FFTW may overwrite `in`. Callers pass scratch.
  fftwf_execute_dft_c2r(impl_->inverse, reinterpret_cast<fftwf_complex*>(const_cast<std::complex<float>*>(in)), out);  // NOLINT
}

const char* RealFft::backendName() { return "fftw3f"; }

#else

// kissfft's real transform; its config holds all scratch, so transforms do
// not allocate.
struct RealFft::Impl {
  kiss_fftr_cfg forward = nullptr;
  kiss_fftr_cfg inverse = nullptr;
  ~Impl() {
    kiss_fftr_free(forward);
    kiss_fftr_free(inverse);
  }
};

RealFft::RealFft(int n) : n_(n), impl_(std::make_unique<Impl>()) {
  if (n < 2 || n % 2 != 0) throw std::invalid_argument("RealFft: length must be even and >= 2, got " + std::to_string(n));
  impl_->forward = kiss_fftr_alloc(n, 0, nullptr, nullptr);
  impl_->inverse = kiss_fftr_alloc(n, 1, nullptr, nullptr);
  if (impl_->forward == nullptr || impl_->inverse == nullptr) throw std::bad_alloc();
}

// kiss_fft_cpx is {float r, i}: layout-compatible with std::complex<float>.
static_assert(sizeof(kiss_fft_cpx) == sizeof(std::complex<float>));

void RealFft::forward(const float* in, std::complex<float>* out) {
  kiss_fftr(impl_->forward, in, reinterpret_cast<kiss_fft_cpx*>(out));  // NOLINT
}

void RealFft::inverse(const std::complex<float>* in, float* out) {
  kiss_fftri(impl_->inverse, reinterpret_cast<const kiss_fft_cpx*>(in), out);  // NOLINT
}

const char* RealFft::backendName() { return "kissfft"; }

#endif

RealFft::~RealFft() = default;
RealFft::RealFft(RealFft&&) noexcept = default;
RealFft& RealFft::operator=(RealFft&&) noexcept = default;

}  // namespace vigil::dsp
