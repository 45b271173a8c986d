#include "vigil/dsp/fft.hpp"

#include <stdexcept>
#include <string>

#if defined(VIGIL_FFT_BACKEND_FFTW)
#include <fftw3.h>
#else
#include <kissfft/kiss_fft.h>
#include <kissfft/kiss_fftr.h>
#include <vector>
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
  if (n < 2) throw std::invalid_argument("RealFft: length must be >= 2, got " + std::to_string(n));
  float* in = fftwf_alloc_real(static_cast<std::size_t>(n));
  fftwf_complex* out = fftwf_alloc_complex(static_cast<std::size_t>(n / 2 + 1));
  const unsigned flags = FFTW_MEASURE | FFTW_UNALIGNED;
  impl_->forward = fftwf_plan_dft_r2c_1d(n, in, out, flags);
  impl_->inverse = fftwf_plan_dft_c2r_1d(n, out, in, flags | FFTW_DESTROY_INPUT);
  fftwf_free(in);
  fftwf_free(out);
}

void RealFft::forward(const float* in, std::complex<float>* out) {
  fftwf_execute_dft_r2c(impl_->forward, const_cast<float*>(in),
                        reinterpret_cast<fftwf_complex*>(out));  // NOLINT
}

void RealFft::inverse(const std::complex<float>* in, float* out) {
  // c2r destroys its input: FFTW may overwrite `in`. Callers pass scratch.
  fftwf_execute_dft_c2r(
      impl_->inverse, reinterpret_cast<fftwf_complex*>(const_cast<std::complex<float>*>(in)), out);  // NOLINT
}

const char* RealFft::backendName() {
  return "fftw3f";
}

#else

// kissfft's real transform for even lengths; its config holds all scratch,
// so transforms do not allocate. Odd lengths (kiss_fftr needs even ones) go
// through the complex transform with scratch allocated here.
struct RealFft::Impl {
  kiss_fftr_cfg forward = nullptr;
  kiss_fftr_cfg inverse = nullptr;
  kiss_fft_cfg complex_forward = nullptr;
  kiss_fft_cfg complex_inverse = nullptr;
  std::vector<kiss_fft_cpx> scratch_in;
  std::vector<kiss_fft_cpx> scratch_out;
  ~Impl() {
    kiss_fftr_free(forward);
    kiss_fftr_free(inverse);
    kiss_fft_free(complex_forward);
    kiss_fft_free(complex_inverse);
  }
};

RealFft::RealFft(int n) : n_(n), impl_(std::make_unique<Impl>()) {
  if (n < 2) throw std::invalid_argument("RealFft: length must be >= 2, got " + std::to_string(n));
  if (n % 2 == 0) {
    impl_->forward = kiss_fftr_alloc(n, 0, nullptr, nullptr);
    impl_->inverse = kiss_fftr_alloc(n, 1, nullptr, nullptr);
    if (impl_->forward == nullptr || impl_->inverse == nullptr) throw std::bad_alloc();
  } else {
    impl_->complex_forward = kiss_fft_alloc(n, 0, nullptr, nullptr);
    impl_->complex_inverse = kiss_fft_alloc(n, 1, nullptr, nullptr);
    if (impl_->complex_forward == nullptr || impl_->complex_inverse == nullptr) throw std::bad_alloc();
    impl_->scratch_in.assign(static_cast<std::size_t>(n), kiss_fft_cpx{0.0f, 0.0f});
    impl_->scratch_out.assign(static_cast<std::size_t>(n), kiss_fft_cpx{0.0f, 0.0f});
  }
}

// kiss_fft_cpx is {float r, i}: layout-compatible with std::complex<float>.
static_assert(sizeof(kiss_fft_cpx) == sizeof(std::complex<float>));

void RealFft::forward(const float* in, std::complex<float>* out) {
  if (impl_->forward != nullptr) {
    kiss_fftr(impl_->forward, in, reinterpret_cast<kiss_fft_cpx*>(out));  // NOLINT
    return;
  }
  const auto n = static_cast<std::size_t>(n_);
  for (std::size_t i = 0; i < n; ++i) impl_->scratch_in[i] = kiss_fft_cpx{in[i], 0.0f};
  kiss_fft(impl_->complex_forward, impl_->scratch_in.data(), impl_->scratch_out.data());
  for (std::size_t k = 0; k < static_cast<std::size_t>(bins()); ++k)
    out[k] = {impl_->scratch_out[k].r, impl_->scratch_out[k].i};
}

void RealFft::inverse(const std::complex<float>* in, float* out) {
  if (impl_->inverse != nullptr) {
    kiss_fftri(impl_->inverse, reinterpret_cast<const kiss_fft_cpx*>(in), out);  // NOLINT
    return;
  }
  // Rebuild the full Hermitian spectrum, X[n-k] = conj(X[k]).
  const auto n = static_cast<std::size_t>(n_);
  const auto b = static_cast<std::size_t>(bins());
  for (std::size_t k = 0; k < b; ++k) impl_->scratch_in[k] = kiss_fft_cpx{in[k].real(), in[k].imag()};
  for (std::size_t k = b; k < n; ++k)
    impl_->scratch_in[k] = kiss_fft_cpx{in[n - k].real(), -in[n - k].imag()};
  kiss_fft(impl_->complex_inverse, impl_->scratch_in.data(), impl_->scratch_out.data());
  for (std::size_t i = 0; i < n; ++i) out[i] = impl_->scratch_out[i].r;
}

const char* RealFft::backendName() {
  return "kissfft";
}

#endif

RealFft::~RealFft() = default;
RealFft::RealFft(RealFft&&) noexcept = default;
RealFft& RealFft::operator=(RealFft&&) noexcept = default;

}  // namespace vigil::dsp
