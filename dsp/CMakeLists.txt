# dsp: pure computation. No files, devices, threads or clocks; no allocation in
# the per-frame path. Depends on third-party maths only.
file(GLOB VIGIL_DSP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/src/*.cpp)
add_library(vigil_dsp STATIC ${VIGIL_DSP_SOURCES})
add_library(vigil::dsp ALIAS vigil_dsp)
target_include_directories(vigil_dsp PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(vigil_dsp PUBLIC opencv_core opencv_imgproc Eigen3::Eigen)
vigil_target_warnings(vigil_dsp)
# Lets the compiler vectorise sqrt in the patch normalisation (no errno side effect).
target_compile_options(vigil_dsp PRIVATE -fno-math-errno)

# The row FFT behind dsp/fft.hpp. kissfft (BSD-3-Clause) is the default so that
# the default build links only permissively licensed code; FFTW (GPL-2+) is opt-in.
if(VIGIL_WITH_FFTW)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(FFTW3F REQUIRED IMPORTED_TARGET fftw3f)
  target_link_libraries(vigil_dsp PRIVATE PkgConfig::FFTW3F)
  target_compile_definitions(vigil_dsp PRIVATE VIGIL_FFT_BACKEND_FFTW=1)
else()
  find_package(kissfft REQUIRED COMPONENTS SHARED float)
  target_link_libraries(vigil_dsp PRIVATE kissfft::kissfft-float)
endif()
