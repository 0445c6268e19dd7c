#include "elbowcal/firmware/realtime.hpp"

#include <sched.h>
#include <sys/mman.h>
#include <sys/resource.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <mutex>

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

namespace {
std::mutex g_problems_mutex;
std::string g_problems;  // "; "-separated
}  // namespace

void note_realtime_problem(const std::string& why) {
  std::lock_guard<std::mutex> lock(g_problems_mutex);
  if (!g_problems.empty()) g_problems += "; ";
  g_problems += why;
}

bool report_realtime_problems() {
  std::lock_guard<std::mutex> lock(g_problems_mutex);
  if (g_problems.empty()) return false;
  bool expected = false;
  if (g_warned.compare_exchange_strong(expected, true)) {
    std::fprintf(stderr, "elbowd: warning: %s; running without real-time guarantees\n", g_problems.c_str());
  }
  return true;
}

bool realtime_warning_printed() { return g_warned.load(); }

namespace {
// True when the effective capability set holds CAP_IPC_LOCK (bit 14), from /proc/self/status.
bool has_cap_ipc_lock() {
  std::FILE* f = std::fopen("/proc/self/status", "re");
  if (f == nullptr) return false;
  char line[256];
  unsigned long long caps = 0;
  bool found = false;
  while (std::fgets(line, sizeof line, f) != nullptr) {
    if (std::sscanf(line, "CapEff: %llx", &caps) == 1) {
      found = true;
      break;
    }
  }
  std::fclose(f);
  return found && ((caps >> 14) & 1ULL) != 0;
}
}  // namespace

bool lock_memory(const RealtimeParams& params) {
  if (!params.enabled) return false;
  // With MCL_FUTURE every later mapping (thread stacks, heap growth) counts against RLIMIT_MEMLOCK;
  // under a finite limit they would start failing. Lock only when nothing can run into the limit.
  rlimit limit{};
  const bool unlimited = getrlimit(RLIMIT_MEMLOCK, &limit) == 0 && limit.rlim_cur == RLIM_INFINITY;
  if (!unlimited && !has_cap_ipc_lock()) {
    note_realtime_problem("mlockall skipped (RLIMIT_MEMLOCK is " + std::to_string(limit.rlim_cur / 1024) +
                       " KiB and no CAP_IPC_LOCK; set LimitMEMLOCK=infinity)");
    return false;
  }
  if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) {
    note_realtime_problem(std::string("mlockall failed (") + std::strerror(errno) +
                       "; needs CAP_IPC_LOCK or LimitMEMLOCK=infinity)");
    return false;
  }
  return true;
}

RtThread::~RtThread() { join(); }

void* RtThread::trampoline(void* self_ptr) {
  auto* self = static_cast<RtThread*>(self_ptr);
  pthread_setname_np(pthread_self(), self->name_.c_str());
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
  if (cpu_ >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(static_cast<unsigned>(cpu_), &set);
    pthread_attr_setaffinity_np(&attr, sizeof(set), &set);
  }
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
    note_realtime_problem(std::string(name) + ": SCHED_FIFO priority " + std::to_string(params.priority) +
                          " not permitted (needs CAP_SYS_NICE or LimitRTPRIO)");
    pthread_attr_setinheritsched(&attr, PTHREAD_INHERIT_SCHED);
    rc = pthread_create(&thread_, &attr, &RtThread::trampoline, this);
  }
  if (rc == EINVAL && cpu_ >= 0) {
    note_realtime_problem(std::string(name) + ": cannot pin to CPU " + std::to_string(cpu_));
    cpu_set_t all;
    CPU_ZERO(&all);
    for (int c = 0; c < CPU_SETSIZE; ++c) CPU_SET(static_cast<unsigned>(c), &all);
    pthread_attr_setaffinity_np(&attr, sizeof(all), &all);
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
