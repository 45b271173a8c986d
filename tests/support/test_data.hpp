#pragma once
// Locating the optional real test data in ../shared/data.
#include <unistd.h>
#include <cstdlib>

#include <filesystem>
#include <optional>
#include <string>

namespace vigil::test {

// Closed-loop patrols run in the optimised release tree only: a patrol is
// ~30 s there and many minutes under AddressSanitizer in a Debug build.
#if defined(__SANITIZE_ADDRESS__) || !defined(NDEBUG)
inline constexpr bool kOptimisedBuild = false;
#else
inline constexpr bool kOptimisedBuild = true;
#endif

// The shared data folder, or nullopt when it is absent (tests then skip).
// VIGIL_SHARED_DATA overrides the compiled-in default.
inline std::optional<std::filesystem::path> sharedDataDir() {
  if (const char* env = std::getenv("VIGIL_SHARED_DATA"); env != nullptr && *env != '\0') {
    std::filesystem::path p(env);
    if (std::filesystem::is_directory(p)) return p;
    return std::nullopt;
  }
  std::filesystem::path p(VIGIL_SHARED_DATA_DEFAULT);
  if (std::filesystem::is_directory(p)) return p;
  return std::nullopt;
}

// A subfolder of the shared data, or nullopt.
inline std::optional<std::filesystem::path> sharedData(const std::string& sub) {
  auto base = sharedDataDir();
  if (!base) return std::nullopt;
  auto p = *base / sub;
  if (!std::filesystem::exists(p)) return std::nullopt;
  return p;
}

// A fresh scratch folder for one test.
inline std::filesystem::path scratchDir(const std::string& name) {
  // Per build tree and per process: the dev and release trees run the same
  // tests at once, and ctest -j runs tests of one executable in parallel.
  const char* env = std::getenv("VIGIL_TEST_TMP");
  const std::filesystem::path base =
      env != nullptr ? std::filesystem::path(env) : std::filesystem::path(VIGIL_TEST_SCRATCH);
  auto p = base / (std::to_string(::getpid()) + "-" + name);
  std::filesystem::remove_all(p);
  std::filesystem::create_directories(p);
  return p;
}

}  // namespace vigil::test

// Skips the current test when the named shared data is absent.
#define VIGIL_REQUIRE_SHARED_DATA(var, sub)                                    \
  auto var##_opt = ::vigil::test::sharedData(sub);                             \
  if (!var##_opt) GTEST_SKIP() << "shared data '" << (sub) << "' not present"; \
  const std::filesystem::path var = *var##_opt
