#pragma once
// Counts heap allocations made by the whole process (our code, OpenCV,
// libstdc++) while a scope is armed. Include this header in exactly ONE
// translation unit of a test executable: it defines the allocation hooks.
//
// Without AddressSanitizer the malloc family is interposed (the executable's
// definitions win over libc's for every shared library) and forwarded to
// glibc's __libc_* entry points; operator new reaches malloc, so it is
// counted too. With AddressSanitizer or ThreadSanitizer (which own malloc
// and operator new) the sanitizer's public allocation hooks count instead.
#include <atomic>
#include <cstddef>
#include <cstdint>

namespace vigil::test {

inline std::atomic<std::uint64_t> g_allocations{0};
inline std::atomic<bool> g_counting{false};

inline void noteAllocation() {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
}

// Counts allocations from construction to count(); not nestable.
class AllocationScope {
 public:
  AllocationScope() : start_(g_allocations.load()) { g_counting.store(true); }
  ~AllocationScope() { g_counting.store(false); }
  AllocationScope(const AllocationScope&) = delete;
  AllocationScope& operator=(const AllocationScope&) = delete;
  std::uint64_t count() const { return g_allocations.load() - start_; }

 private:
  std::uint64_t start_;
};

}  // namespace vigil::test

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
// Part of the sanitizer runtime's public interface (declared in LLVM's
// sanitizer/allocator_interface.h, which GCC does not ship).
extern "C" int __sanitizer_install_malloc_and_free_hooks(  // NOLINT(bugprone-reserved-identifier)
    void (*malloc_hook)(const volatile void*, std::size_t), void (*free_hook)(const volatile void*));

namespace vigil::test {
inline void asanMallocHook(const volatile void* /*ptr*/, std::size_t /*size*/) {
  noteAllocation();
}
inline void asanFreeHook(const volatile void* /*ptr*/) {}
// Installed before main() by a static initialiser.
inline const bool g_hooks_installed = [] {
  __sanitizer_install_malloc_and_free_hooks(asanMallocHook, asanFreeHook);
  return true;
}();
}  // namespace vigil::test

#else
#include <cerrno>
#include <cstdlib>
// glibc declares the malloc family noexcept (__THROW) in C++; the
// definitions must match.

extern "C" {
void* __libc_malloc(std::size_t size);                           // NOLINT(bugprone-reserved-identifier)
void* __libc_calloc(std::size_t n, std::size_t size);            // NOLINT(bugprone-reserved-identifier)
void* __libc_realloc(void* ptr, std::size_t size);               // NOLINT(bugprone-reserved-identifier)
void* __libc_memalign(std::size_t alignment, std::size_t size);  // NOLINT(bugprone-reserved-identifier)
void __libc_free(void* ptr);                                     // NOLINT(bugprone-reserved-identifier)

void* malloc(std::size_t size) noexcept {
  vigil::test::noteAllocation();
  return __libc_malloc(size);
}
void* calloc(std::size_t n, std::size_t size) noexcept {
  vigil::test::noteAllocation();
  return __libc_calloc(n, size);
}
void* realloc(void* ptr, std::size_t size) noexcept {
  vigil::test::noteAllocation();
  return __libc_realloc(ptr, size);
}
void free(void* ptr) noexcept {
  __libc_free(ptr);
}
void* memalign(std::size_t alignment, std::size_t size) noexcept {
  vigil::test::noteAllocation();
  return __libc_memalign(alignment, size);
}
void* aligned_alloc(std::size_t alignment, std::size_t size) noexcept {
  vigil::test::noteAllocation();
  return __libc_memalign(alignment, size);
}
int posix_memalign(void** out, std::size_t alignment, std::size_t size) noexcept {
  vigil::test::noteAllocation();
  void* p = __libc_memalign(alignment, size);
  if (p == nullptr) return ENOMEM;
  *out = p;
  return 0;
}
}
#endif
