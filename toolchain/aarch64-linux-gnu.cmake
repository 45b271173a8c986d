# Cross toolchain for arm64 onboard computers (Raspberry Pi 4/5, Jetson):
# Debian 12's g++-aarch64-linux-gnu against a sysroot of arm64 Debian 12
# packages unpacked into a folder by toolchain/make-sysroot (docs/cross-build.md).
#
# The sysroot: VIGIL_SYSROOT (cache variable or environment variable), else
# build/sysroot-aarch64 (where make-sysroot puts it). The test binaries run
# under qemu-user (CMAKE_CROSSCOMPILING_EMULATOR), so ctest works unchanged.
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)
set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)

if(NOT VIGIL_SYSROOT)
  if(DEFINED ENV{VIGIL_SYSROOT} AND NOT "$ENV{VIGIL_SYSROOT}" STREQUAL "")
    set(VIGIL_SYSROOT "$ENV{VIGIL_SYSROOT}")
  else()
    # A link into make-sysroot's cache folder; used as is (not resolved), so
    # that the compile commands, and ccache's hits, survive a new sysroot.
    get_filename_component(VIGIL_SYSROOT "${CMAKE_CURRENT_LIST_DIR}/../build/sysroot-aarch64" ABSOLUTE)
  endif()
  set(VIGIL_SYSROOT "${VIGIL_SYSROOT}" CACHE PATH "The arm64 sysroot (toolchain/make-sysroot)")
endif()
if(NOT EXISTS "${VIGIL_SYSROOT}/usr/lib/aarch64-linux-gnu")
  message(FATAL_ERROR "No arm64 sysroot at ${VIGIL_SYSROOT}: run toolchain/make-sysroot "
                      "(or make cross-aarch64), or set VIGIL_SYSROOT")
endif()
# try_compile projects read this file again: hand them the sysroot.
list(APPEND CMAKE_TRY_COMPILE_PLATFORM_VARIABLES VIGIL_SYSROOT)

set(CMAKE_SYSROOT "${VIGIL_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH "${VIGIL_SYSROOT}")
set(CMAKE_FIND_ROOT_PATH_MODE_PROGRAM NEVER)
set(CMAKE_FIND_ROOT_PATH_MODE_LIBRARY ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_INCLUDE ONLY)
set(CMAKE_FIND_ROOT_PATH_MODE_PACKAGE ONLY)

# The sysroot's shared libraries need others (OpenCV: dozens) that the link
# of an executable must find without a dynamic loader: -rpath-link for the
# multiarch folders (bookworm ships libraries in both /lib and /usr/lib).
foreach(dir lib/aarch64-linux-gnu usr/lib/aarch64-linux-gnu)
  string(APPEND CMAKE_EXE_LINKER_FLAGS_INIT " -Wl,-rpath-link,${VIGIL_SYSROOT}/${dir}")
  string(APPEND CMAKE_SHARED_LINKER_FLAGS_INIT " -Wl,-rpath-link,${VIGIL_SYSROOT}/${dir}")
endforeach()

# pkg-config (libgpiod in drivers/CMakeLists.txt, FFTW when opted in): the
# sysroot's .pc files only, their paths prefixed with the sysroot.
set(ENV{PKG_CONFIG_DIR} "")
set(ENV{PKG_CONFIG_PATH} "")
set(ENV{PKG_CONFIG_LIBDIR}
    "${VIGIL_SYSROOT}/usr/lib/aarch64-linux-gnu/pkgconfig:${VIGIL_SYSROOT}/usr/share/pkgconfig")
set(ENV{PKG_CONFIG_SYSROOT_DIR} "${VIGIL_SYSROOT}")

# ctest (and gtest_discover_tests) run the arm64 binaries under qemu-user;
# -L makes qemu load the dynamic loader and libraries from the sysroot.
find_program(VIGIL_QEMU_AARCH64 qemu-aarch64-static)
if(VIGIL_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR "${VIGIL_QEMU_AARCH64};-L;${VIGIL_SYSROOT}")
endif()
