#include "vigil/rtos/pi_mutex.hpp"

#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <system_error>

namespace vigil::rtos {

namespace {

[[noreturn]] void abortOn(const char* what, int error) {
  // No exceptions from lock/unlock (they sit in noexcept destructors of the
  // lock guards); stderr is all that is safe here.
  std::fprintf(stderr, "vigil::rtos::PiMutex: %s failed: %s\n", what, std::strerror(error));
  std::abort();
}

}  // namespace

PiMutex::PiMutex() {
  pthread_mutexattr_t attr;
  if (const int e = pthread_mutexattr_init(&attr); e != 0)
    throw std::system_error(e, std::generic_category(), "pthread_mutexattr_init");
  priority_inheritance_ = pthread_mutexattr_setprotocol(&attr, PTHREAD_PRIO_INHERIT) == 0;
  int e = pthread_mutex_init(&mutex_, &attr);
  if (e != 0 && priority_inheritance_) {
    // Refused at init (e.g. ENOTSUP): an ordinary mutex rather than none.
    priority_inheritance_ = false;
    pthread_mutexattr_setprotocol(&attr, PTHREAD_PRIO_NONE);
    e = pthread_mutex_init(&mutex_, &attr);
  }
  pthread_mutexattr_destroy(&attr);
  if (e != 0) throw std::system_error(e, std::generic_category(), "pthread_mutex_init");
}

PiMutex::~PiMutex() {
  pthread_mutex_destroy(&mutex_);
}

void PiMutex::lock() {
  if (const int e = pthread_mutex_lock(&mutex_); e != 0) abortOn("pthread_mutex_lock", e);
}

bool PiMutex::try_lock() {
  const int e = pthread_mutex_trylock(&mutex_);
  if (e == 0) return true;
  if (e == EBUSY) return false;
  abortOn("pthread_mutex_trylock", e);
}

void PiMutex::unlock() {
  if (const int e = pthread_mutex_unlock(&mutex_); e != 0) abortOn("pthread_mutex_unlock", e);
}

}  // namespace vigil::rtos
