// Real-time set-up of elbowd's threads: SCHED_FIFO through explicit pthread attributes, CPU pinning,
// mlockall, and a prefaulted stack. Where the process is not permitted (no CAP_SYS_NICE / rtprio
// limit, no CAP_IPC_LOCK / memlock limit) it falls back to normal scheduling and prints ONE warning
// for the whole process.
#pragma once

#include <pthread.h>

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <functional>
#include <string>

namespace elbowcal::firmware {

struct RealtimeParams {
  bool enabled = true;   ///< false: never try (no warning either)
  int priority = 50;     ///< SCHED_FIFO priority, 1..98
  int cpu = -1;          ///< pin to this CPU; -1: no pinning
};

/// Stack size of elbowd's threads [bytes]; small and fixed so mlockall does not pin 8 MB each.
/// glibc places static TLS inside this mapping; the sanitizers' per-thread state there is large.
#if defined(__SANITIZE_THREAD__) || defined(__SANITIZE_ADDRESS__)
inline constexpr std::size_t kThreadStackBytes = 16 * 1024 * 1024;
#else
inline constexpr std::size_t kThreadStackBytes = 1024 * 1024;
#endif
/// Bytes of stack touched at thread start so the tick never page-faults on it [bytes].
inline constexpr std::size_t kPrefaultStackBytes = 128 * 1024;

/// mlockall(MCL_CURRENT | MCL_FUTURE). False (problem noted) when not permitted.
bool lock_memory(const RealtimeParams& params);

/// Records why a real-time feature is unavailable (main thread, during start-up).
void note_realtime_problem(const std::string& why);
/// Prints the ONE fallback warning naming every recorded problem (once per process; later calls
/// print nothing). Returns true when there was something to warn about.
bool report_realtime_problems();
/// True when the warning was printed (for tests).
bool realtime_warning_printed();

/// A joinable thread with a fixed stack, started SCHED_FIFO when permitted (else SCHED_OTHER, problem
/// noted), pinned through its attributes. The body runs after the stack was prefaulted.
class RtThread {
 public:
  RtThread() = default;
  ~RtThread();
  RtThread(const RtThread&) = delete;
  RtThread& operator=(const RtThread&) = delete;

  /// `name` (<= 15 chars) shows in top/ps. `realtime` false: a normal thread (writer, control).
  bool start(const char* name, const RealtimeParams& params, bool realtime, std::function<void()> body,
             std::string& error);
  void join();
  bool running() const { return started_; }
  /// True when this thread actually got SCHED_FIFO.
  bool is_fifo() const { return fifo_.load(std::memory_order_acquire); }

 private:
  static void* trampoline(void* self);
  pthread_t thread_{};
  bool started_ = false;
  std::function<void()> body_;
  std::string name_;
  int cpu_ = -1;
  std::atomic<bool> fifo_{false};
};

}  // namespace elbowcal::firmware
