#include "vigil/rtos/memory_lock.hpp"

#include <alloca.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <cerrno>
#include <cstring>

namespace vigil::rtos {

namespace {

constexpr std::size_t kPageBytes = 4096;  // the smallest page on our targets: touching each 4 KiB is enough

std::string describeFailure(int error) {
  std::string message = "mlockall(MCL_CURRENT | MCL_FUTURE) failed (";
  message += std::strerror(error);
  message += "): memory stays pageable, expect page-fault latency in the real-time tasks";
  if (error == EPERM || error == ENOMEM) {
    rlimit limit{};
    if (getrlimit(RLIMIT_MEMLOCK, &limit) == 0 && limit.rlim_cur != RLIM_INFINITY) {
      message += "; RLIMIT_MEMLOCK is ";
      message += std::to_string(limit.rlim_cur / 1024);
      message += " KiB: grant CAP_IPC_LOCK or raise the limit (ulimit -l, LimitMEMLOCK= in the unit)";
    } else {
      message += "; grant CAP_IPC_LOCK";
    }
  }
  return message;
}

}  // namespace

MemoryLockResult lockMemory() {
  MemoryLockResult result;
  if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
    result.locked = true;
    return result;
  }
  result.error = errno;
  result.message = describeFailure(result.error);
  return result;
}

void unlockMemory() {
  munlockall();
}

void prefaultStack(std::size_t bytes) {
  if (bytes == 0) return;
  // alloca, not a fixed array: the size is the caller's. Writes through a
  // volatile pointer so the compiler cannot drop them; one per page suffices.
  auto* stack = static_cast<volatile unsigned char*>(alloca(bytes));
  for (std::size_t i = 0; i < bytes; i += kPageBytes) stack[i] = 0;
  stack[bytes - 1] = 0;
}

}  // namespace vigil::rtos
