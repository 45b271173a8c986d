#pragma once
// Keeping the real-time path free of page faults: a page fault in a control
// cycle costs from microseconds (minor: zero a page) to milliseconds (major:
// read it back from disk). lockMemory() pins every page the process has and
// will have in RAM (mlockall(MCL_CURRENT | MCL_FUTURE)); prefaultStack()
// touches a task's stack once at start-up so its first cycles do not fault
// the stack pages in one by one.
//
// Both are best effort: without CAP_IPC_LOCK the kernel allows only
// RLIMIT_MEMLOCK bytes (often 8 MiB, less than any process with a few
// threads maps), and a robot that cannot lock its memory is a robot with
// worse latency, not a robot that must not drive. So the result says what
// happened, for the caller to log as a warning; nothing here is fatal.
//
// Under AddressSanitizer/ThreadSanitizer the sanitizer runtime replaces
// mlockall by a no-op that succeeds (locking the shadow memory would pin
// terabytes); the result then says "locked" without meaning it.
#include <cstddef>
#include <string>

namespace vigil::rtos {

struct MemoryLockResult {
  bool locked = false;
  int error = 0;        // errno of mlockall when !locked (EPERM, ENOMEM, ...)
  std::string message;  // one line for the log, empty when locked
};

// Start-up, before the real-time threads run: call once in main().
MemoryLockResult lockMemory();

// Undoes lockMemory() (tests; a process that is shutting down need not).
void unlockMemory();

// Touches `bytes` of the calling thread's stack below the caller's frame, so
// those pages are mapped (and, after lockMemory(), pinned) before the first
// cycle. Call at the top of a task's thread with a size well below the
// thread's stack size (the default is 8 MiB; a few hundred KiB is typical).
void prefaultStack(std::size_t bytes);

}  // namespace vigil::rtos
