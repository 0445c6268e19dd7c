#include "elbowcal/firmware/realtime.hpp"

#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

namespace elbowcal::firmware {

namespace {
std::atomic<bool> g_warned{false};

// Touch the stack below us so its pages are resident (and locked, after mlockall) before the loop.
__attribute__((noinline)) void prefault_stack() {
  volatile unsigned char buffer[kPrefaultStackBytes];
  for (std::size_t i = 0; i < sizeof(buffer); i += 4096) buffer[i] = 0;
  buffer[sizeof(buffer) - 1] = 0;
}
}  // namespace

void warn_realtime_once(const std::string& message) {
  bool expected = false;
  if (g_warned.compare_exchange_strong(expected, true)) {
    std::fprintf(stderr, "elbowd: warning: %s; running without real-time guarantees\n", message.c_str());
  }
}

bool realtime_warning_printed() { return g_warned.load(); }

bool lock_memory(const RealtimeParams& params) {
  if (!params.enabled) return false;
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    warn_realtime_once(std::string("mlockall failed (") + std::strerror(errno) +
                       "; needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)");
    return false;
  }
  return true;
}

RtThread::~RtThread() { join(); }

void* RtThread::trampoline(void* self_ptr) {
  auto* self = static_cast<RtThread*>(self_ptr);
  pthread_setname_np(pthread_self(), self->name_.c_str());
  if (self->cpu_ >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<unsigned>(self->cpu_), &set);
    if (pthread_setaffinity_np(pthread_self(), sizeof(set), &set) != 0) {
      warn_realtime_once("cannot pin " + self->name_ + " to CPU " + std::to_string(self->cpu_));
    }
  }
  int policy = 0;
  sched_param sp{};
  if (pthread_getschedparam(pthread_self(), &policy, &sp) == 0 && policy == SCHED_FIFO) {
    self->fifo_.store(true, std::memory_order_release);
  }
  prefault_stack();
  self->body_();
  return nullptr;
}

bool RtThread::start(const char* name, const RealtimeParams& params, bool realtime, std::function<void()> body,
                     std::string& error) {
  body_ = std::move(body);
  name_ = name;
  cpu_ = realtime ? params.cpu : -1;
  pthread_attr_t attr;
  pthread_attr_init(&attr);
  pthread_attr_setstacksize(&attr, kThreadStackBytes);
  bool want_fifo = realtime && params.enabled;
  if (want_fifo) {
    // Explicit attributes: the new thread starts SCHED_FIFO instead of inheriting SCHED_OTHER.
    sched_param sp{};
    sp.sched_priority = params.priority;
    pthread_attr_setinheritsched(&attr, PTHREAD_EXPLICIT_SCHED);
    pthread_attr_setschedpolicy(&attr, SCHED_FIFO);
    pthread_attr_setschedparam(&attr, &sp);
  }
  int rc = pthread_create(&thread_, &attr, &RtThread::trampoline, this);
  if (rc == EPERM && want_fifo) {
    warn_realtime_once(std::string("SCHED_FIFO priority ") + std::to_string(params.priority) +
                       " not permitted (needs CAP_SYS_NICE or LimitRTPRIO)");
    pthread_attr_setinheritsched(&attr, PTHREAD_INHERIT_SCHED);
    rc = pthread_create(&thread_, &attr, &RtThread::trampoline, this);
  }
  pthread_attr_destroy(&attr);
  if (rc != 0) {
    error = std::string("cannot start thread ") + name + ": " + std::strerror(rc);
    return false;
  }
  started_ = true;
  return true;
}

void RtThread::join() {
  if (started_) {
    pthread_join(thread_, nullptr);
    started_ = false;
  }
}

}  // namespace elbowcal::firmware
