#include <poll.h>

#include <algorithm>
#include <array>
#include <cerrno>
#include <limits>

#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::hal {

EdgeEventSource::Wait wait_any_edge(std::span<EdgeEventSource* const> lines, const MonotonicClock& clock,
                                    int64_t timeout_ns, std::size_t& which, EdgeEvent& event) {
  using Wait = EdgeEventSource::Wait;
  which = 0;
  if (lines.empty() || lines.size() > kMaxWaitLines) return Wait::error;
  const int64_t deadline = clock.now_ns() + std::max<int64_t>(timeout_ns, 0);

  std::array<pollfd, kMaxWaitLines> fds{};
  std::array<std::size_t, kMaxWaitLines> fd_line{};
  std::size_t nfds = 0;
  for (std::size_t i = 0; i < lines.size(); ++i) {
    const int fd = lines[i]->event_fd();
    if (fd >= 0) {
      fds[nfds] = pollfd{fd, POLLIN | POLLPRI, 0};
      fd_line[nfds++] = i;
    }
  }

  for (;;) {
    const int64_t now = clock.now_ns();
    // Simulated lines: serve the earliest edge that is already due.
    int64_t earliest = std::numeric_limits<int64_t>::max();
    std::size_t earliest_line = lines.size();
    for (std::size_t i = 0; i < lines.size(); ++i) {
      if (lines[i]->event_fd() >= 0) continue;
      const int64_t t = lines[i]->next_edge_ns();
      if (t >= 0 && t < earliest) {
        earliest = t;
        earliest_line = i;
      }
    }
    if (earliest_line < lines.size() && earliest <= now) {
      const Wait r = lines[earliest_line]->wait_edge(0, event);
      if (r != Wait::timeout) {
        which = earliest_line;
        return r;
      }
      continue;  // the hint was conservative (e.g. a stuck line); the model has moved on
    }
    if (now >= deadline) {
      // Last non-blocking look at the real lines.
      if (nfds == 0) return Wait::timeout;
    }
    const int64_t wake = std::min(deadline, earliest);
    if (nfds > 0) {
      const int64_t wait_ns = std::max<int64_t>(wake - now, 0);
      const int timeout_ms = static_cast<int>(std::min<int64_t>((wait_ns + 999'999) / 1'000'000, 60'000));
      for (std::size_t k = 0; k < nfds; ++k) fds[k].revents = 0;
      const int r = ::poll(fds.data(), static_cast<nfds_t>(nfds), timeout_ms);
      if (r < 0 && errno != EINTR) return Wait::error;
      if (r < 0) return Wait::timeout;  // a signal: let the caller look at its stop flag
      for (std::size_t k = 0; k < nfds; ++k) {
        if (fds[k].revents == 0) continue;
        which = fd_line[k];
        if (fds[k].revents & (POLLERR | POLLNVAL)) return Wait::error;
        const Wait w = lines[which]->wait_edge(0, event);
        if (w != Wait::timeout) return w;
      }
      if (r == 0 && clock.now_ns() >= deadline && earliest > deadline) return Wait::timeout;
    } else {
      clock.sleep_until_ns(wake);
    }
  }
}

}  // namespace elbowcal::hal
