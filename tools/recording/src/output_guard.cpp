#include "elbowcal/recording/output_guard.hpp"

#include <unistd.h>

#include <csignal>
#include <cstring>

namespace elbowcal::recording {

namespace {

constexpr std::size_t kMaxPath = 4096;
char g_paths[kMaxGuardedFiles][kMaxPath];
volatile std::sig_atomic_t g_count = 0;
bool g_installed = false;
constexpr int kSignals[] = {SIGINT, SIGTERM, SIGHUP, SIGQUIT};

extern "C" void remove_outputs_and_reraise(int sig) {
  const auto n = static_cast<std::size_t>(g_count);
  for (std::size_t i = 0; i < n && i < kMaxGuardedFiles; ++i) ::unlink(g_paths[i]);
  std::signal(sig, SIG_DFL);
  std::raise(sig);
}

}  // namespace

void install_output_guard() {
  if (g_installed) return;
  g_installed = true;
  struct sigaction action {};
  action.sa_handler = remove_outputs_and_reraise;
  sigemptyset(&action.sa_mask);
  for (const int sig : kSignals) sigaddset(&action.sa_mask, sig);  // one handler run at a time
  for (const int sig : kSignals) {
    struct sigaction old {};
    // A signal the caller ignores (nohup, a background job's SIGINT) stays ignored.
    if (sigaction(sig, nullptr, &old) == 0 && old.sa_handler == SIG_IGN) continue;
    sigaction(sig, &action, nullptr);
  }
}

bool guard_output(const std::string& path) {
  const auto n = static_cast<std::size_t>(g_count);
  if (n >= kMaxGuardedFiles || path.size() >= kMaxPath) return false;
  std::memcpy(g_paths[n], path.c_str(), path.size() + 1);
  g_count = static_cast<std::sig_atomic_t>(n + 1);  // published after the path is complete
  return true;
}

void release_outputs() { g_count = 0; }

}  // namespace elbowcal::recording
