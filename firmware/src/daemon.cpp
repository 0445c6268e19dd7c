#include "elbowcal/firmware/daemon.hpp"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/eventfd.h>
#include <sys/signalfd.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <ctime>

#include "elbowcal/firmware/controls.hpp"
#include "elbowcal/recording/replay_setup.hpp"
#include "elbowcal/recording/rom_report.hpp"
#include "elbowcal/hal/clock.hpp"

namespace elbowcal::firmware {

namespace {

// Relaxed add on a counter that only one thread writes.
inline void bump(std::atomic<uint64_t>& counter, uint64_t n = 1) {
  counter.store(counter.load(std::memory_order_relaxed) + n, std::memory_order_relaxed);
}

int64_t real_now_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1'000'000'000 + ts.tv_nsec;
}

}  // namespace

// ================================================================================================
// Acquisition

Acquisition::Acquisition(ImuHardware& upper, ImuHardware& fore, const hal::MonotonicClock& clock, AcqRing& ring,
                         SharedStatus& status)
    : imus_{&upper, &fore}, clock_(clock), ring_(ring), status_(status) {}

bool Acquisition::start_chips(std::string& error) {
  for (ImuHardware* h : imus_) {
    if (!h->imu || !h->data_ready) {
      error = std::string(h->label) + ": no LSM6DSO or no data-ready line configured";
      return false;
    }
    h->imu->set_data_ready_line(h->data_ready);  // INT1 is checked low through the GPIO before each reset
    if (!h->imu->start()) {
      error = std::string(h->label) + " LSM6DSO: " + h->imu->last_error();
      return false;
    }
    if (h->mag && !h->mag->start()) {
      error = std::string(h->label) + " LIS3MDL: " + h->mag->last_error();
      return false;
    }
  }
  return true;
}

void Acquisition::read_imu(int which, int64_t edge_ns) {
  ImuHardware& h = *imus_[which];
  drivers::ImuReading reading;
  if (h.imu->on_data_ready(edge_ns, reading) != drivers::ReadStatus::sample) return;
  const drivers::ScaleCheck& scale = h.imu->scale_check();
  if (scale.state == drivers::ScaleCheck::State::mismatch)
    status_.scale_mismatch_permille[which].store(static_cast<int>(std::lround(scale.ratio * 1000.0)),
                                                 std::memory_order_relaxed);
  if (h.mag) {
    // The magnetometer runs on its own rate (155 Hz); it is polled at each IMU sample and held, so
    // every IMU sample carries the newest field (documented in docs/firmware.md).
    drivers::MagReading mag;
    if (h.mag->poll(clock_.now_ns(), mag) == drivers::ReadStatus::sample) {
      held_mag_[which].mag = mag.field_uT;
      have_mag_[which] = true;
    }
    if (!have_mag_[which]) return;  // 9D: no sample without a field (the raw log needs every column)
  }
  AcqRecord record;
  record.imu = static_cast<uint8_t>(which);
  record.sample.t_ns = reading.t_ns;
  record.sample.imu.gyr_rad_s = h.imu_mount * reading.gyr_rad_s;  // chip axes -> board axes
  record.sample.imu.acc_m_s2 = h.imu_mount * reading.acc_m_s2;
  if (h.mag) {
    record.sample.imu.mag = h.mag_mount * held_mag_[which].mag;
    record.sample.imu.has_mag = true;
  }
  ring_.push(record);  // never blocks: a full ring drops and counts (reported by the tick thread)
  bump(which == 0 ? status_.samples_upper : status_.samples_fore);
}

void Acquisition::step(int64_t timeout_ns) {
  // A driver re-initialising runs one short step per wake-up: wake when its next step is due.
  const int64_t now = clock_.now_ns();
  for (const ImuHardware* h : imus_) {
    timeout_ns = std::min(timeout_ns, std::max<int64_t>(0, h->imu->next_init_step_ns() - now));
    if (h->mag) timeout_ns = std::min(timeout_ns, std::max<int64_t>(0, h->mag->next_init_step_ns() - now));
  }
  hal::EdgeEventSource* lines[2] = {imus_[0]->data_ready, imus_[1]->data_ready};
  std::size_t which = 0;
  hal::EdgeEvent event;
  const auto result = hal::wait_any_edge(std::span<hal::EdgeEventSource* const>(lines, 2), clock_, timeout_ns,
                                         which, event);
  if (result == hal::EdgeEventSource::Wait::event) {
    if (event.rising && which < 2) read_imu(static_cast<int>(which), event.t_ns);
  } else if (result == hal::EdgeEventSource::Wait::error) {
    bump(status_.acq_wait_errors);
    // A broken line must not turn this into a busy loop.
    clock_.sleep_until_ns(clock_.now_ns() + 10'000'000);
  }
  bool fault = false;
  for (ImuHardware* h : imus_) {
    h->imu->service();
    if (h->imu->state() == drivers::DriverState::fault) fault = true;
    if (h->mag) {
      h->mag->service();
      if (h->mag->state() == drivers::DriverState::fault) fault = true;
    }
  }
  status_.sensor_fault.store(fault, std::memory_order_relaxed);
}

void Acquisition::run(const std::atomic<bool>& stop) {
  // Two sample periods: long enough to not spin, short enough for the drivers' watchdogs.
  constexpr int64_t kWaitTimeoutNs = 20'000'000;
  while (!stop.load(std::memory_order_acquire)) step(kWaitTimeoutNs);
}

const char* Acquisition::fault_text() const {
  for (const ImuHardware* h : imus_) {
    if (h->imu && h->imu->state() == drivers::DriverState::fault) return h->imu->last_error();
    if (h->mag && h->mag->state() == drivers::DriverState::fault) return h->mag->last_error();
  }
  return "";
}

// ================================================================================================
// TickProcessor

TickProcessor::TickProcessor(const PairingParams& pairing, ElbowTracker& tracker, AcqRing& acq, OutRing& out,
                             SharedStatus& status, int wake_fd)
    : pairer_(pairing), tracker_(tracker), acq_(acq), out_(out), status_(status), wake_fd_(wake_fd) {}

bool TickProcessor::tick(int64_t tick_ns) {
  AcqRecord in;
  while (acq_.pop(in)) {
    if (in.imu == 0) {
      pairer_.push_upper(in.sample);
    } else {
      pairer_.push_fore(in.sample);
    }
  }
  const uint64_t dropped = acq_.take_dropped();
  if (dropped != 0) bump(status_.acq_dropped, dropped);
  if (status_.rezero_requested.exchange(false, std::memory_order_acq_rel)) {
    tracker_.request_rezero();
    rezero_pending_ = true;
    bump(status_.rezeros);
  }

  TickRecord record;
  if (pairer_.pair(tick_ns, record.input, record.newest_edge_ns) != PairResult::paired) {
    // 50 ticks (0.5 s) without a pair is a fault for the LED; single skips are only counted.
    if (++stall_ticks_ >= 50) status_.stream_stalled.store(true, std::memory_order_relaxed);
    return false;
  }
  stall_ticks_ = 0;
  status_.stream_stalled.store(false, std::memory_order_relaxed);
  record.output = tracker_.tick(record.input);
  record.tick_ns = tick_ns;
  record.rezeroed = rezero_pending_;
  rezero_pending_ = false;
  status_.tracker_state.store(static_cast<uint8_t>(record.output.state), std::memory_order_relaxed);
  status_.last_output_clock_ns.store(tick_ns, std::memory_order_relaxed);
  bump(status_.outputs);
  if (!out_.push(record)) {
    bump(status_.out_dropped);
    return false;
  }
  if (wake_fd_ >= 0) {
    // eventfd: a non-blocking 8-byte write that wakes the writer; it never allocates or waits.
    const uint64_t one = 1;
    [[maybe_unused]] const ssize_t n = ::write(wake_fd_, &one, sizeof one);
  }
  return true;
}

void TickProcessor::on_timer(int64_t first_tick_ns, int64_t period_ns, uint64_t expirations) {
  if (expirations == 0) return;
  pairer_.set_epoch_tick(first_tick_ns);
  const uint64_t missed = expirations - 1;
  const uint64_t newest = tick_index_ + missed;
  // Process the missed ticks late while the pairing history still covers them.
  const uint64_t from = missed > kMaxCatchUp ? newest - kMaxCatchUp : tick_index_;
  for (uint64_t k = from; k <= newest; ++k) tick(first_tick_ns + static_cast<int64_t>(k) * period_ns);
  tick_index_ = newest + 1;
  bump(status_.ticks, expirations);
  if (missed != 0) {
    bump(status_.missed_ticks, missed);
    bump(status_.caught_up_ticks, newest - from);
  }
}

// ================================================================================================
// OutputWriter

OutputWriter::OutputWriter(OutRing& ring, const OutputOptions& options, const hal::MonotonicClock& clock,
                           SharedStatus& status)
    : ring_(ring), options_(options), clock_(clock), status_(status), rom_(std::make_unique<RangeOfMotion>()) {}

OutputWriter::~OutputWriter() {
  if (udp_fd_ >= 0) ::close(udp_fd_);
}

bool OutputWriter::open(std::string& error) {
  recording::OutputPrecision precision;
  if (options_.full_precision) precision = {-1, -1, -1};
  if (options_.stdout_format != StdoutFormat::none) {
    stdout_writer_ = std::make_unique<recording::OutputCsvWriter>(
        options_.stdout_stream,
        options_.stdout_format == StdoutFormat::json ? recording::OutputFormat::json_lines : recording::OutputFormat::csv,
        precision);
    if (!stdout_writer_->write_header() || !stdout_writer_->finish()) {
      error = "cannot write the output header to stdout";
      return false;
    }
  }
  if (options_.udp_enabled) {
    udp_formatter_ = std::make_unique<recording::OutputCsvWriter>(nullptr, recording::OutputFormat::json_lines, precision);
    udp_fd_ = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC | SOCK_NONBLOCK, 0);
    if (udp_fd_ < 0) {
      error = std::string("UDP socket: ") + std::strerror(errno);
      return false;
    }
    sockaddr_in addr{};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(options_.udp_port);
    if (inet_pton(AF_INET, options_.udp_address.c_str(), &addr.sin_addr) != 1) {
      error = "UDP address '" + options_.udp_address + "' is not an IPv4 address";
      return false;
    }
    static_assert(sizeof(addr) <= sizeof(udp_addr_));
    std::memcpy(udp_addr_.data(), &addr, sizeof addr);
  }
  if (!options_.raw_log_path.empty()) {
    recording::RecordingColumns columns;
    columns.mag_upper = options_.raw_log_mag_upper;
    columns.mag_fore = options_.raw_log_mag_fore;
    columns.comments = options_.raw_log_comments;
    columns.rezero = true;  // a replay re-zeroes where the device did
    // O_EXCL decides: an automatic name taken meanwhile by another instance moves on to a free suffix.
    const std::string first = options_.raw_log_path;
    const std::string stem = first.size() > 4 && first.compare(first.size() - 4, 4, ".csv") == 0
                                 ? first.substr(0, first.size() - 4)
                                 : first;
    std::string path = first;
    for (int suffix = 2; !raw_log_.open(path, columns, error); ++suffix) {
      if (!options_.raw_log_path_automatic || suffix > 999 || ::access(path.c_str(), F_OK) != 0) return false;
      path = stem;
      path += '-';
      path += std::to_string(suffix);
      path += ".csv";
    }
    options_.raw_log_path = path;
  }
  next_flush_ns_ = real_now_ns() + options_.flush_interval_ns;
  next_sync_ns_ = real_now_ns() + 10'000'000'000;
  return true;
}

void OutputWriter::write_record(const TickRecord& record) {
  const recording::OutputRecord out = recording::make_output_record(record.output);
  rom_->add(record.output, kTickStep_s);
  if (record.rezeroed) {
    // Said here, not by the tick (no I/O there): the sample time the re-zero took effect at.
    std::fprintf(stderr, "elbowd: re-zero applied at t = %.3f s (the tracker zeroes on the next still pose)\n",
                 record.input.t_s);
  }
  if (stdout_writer_) stdout_writer_->write(out);
  if (udp_formatter_) {
    const std::string_view line = udp_formatter_->format(out);
    sockaddr_in addr{};
    std::memcpy(&addr, udp_addr_.data(), sizeof addr);
    // Non-blocking and best effort: a missing listener (ECONNREFUSED) or a full socket buffer only counts.
    if (::sendto(udp_fd_, line.data(), line.size(), MSG_DONTWAIT, reinterpret_cast<const sockaddr*>(&addr),
                 sizeof addr) < 0) {
      ++udp_errors_;
      report_udp_errors(errno);
    }
  }
  if (raw_log_.is_open()) {
    std::string err;
    if (!raw_log_.write(record.input, std::nullopt, err, record.rezeroed)) raw_log_failed(err);
  }
  if (options_.http) options_.http->publish(record.output, record.rezeroed);  // never blocks
  ++rows_;
}

void OutputWriter::raw_log_failed(const std::string& err) {
  // Said at once (the writer thread may print), once: the writer's error is sticky, so every later
  // row fails the same way. The LED shows the fault pattern from here on.
  if (!error_.empty()) return;
  error_ = err;
  status_.output_fault.store(true, std::memory_order_relaxed);
  std::fprintf(stderr, "elbowd: raw log: %s; the rest of this run is not logged (%llu rows reached the file)\n",
               err.c_str(), static_cast<unsigned long long>(raw_log_.rows_in_file()));
}

void OutputWriter::report_udp_errors(int err) {
  const int64_t now = real_now_ns();
  if (now < next_udp_report_ns_) return;
  next_udp_report_ns_ = now + 10'000'000'000;  // rate limit: a missing listener fails every row
  std::fprintf(stderr, "elbowd: udp %s:%u: send failed (%s); %llu errors so far, reported at most every 10 s\n",
               options_.udp_address.c_str(), static_cast<unsigned>(options_.udp_port), std::strerror(err),
               static_cast<unsigned long long>(udp_errors_));
  udp_errors_reported_ = udp_errors_;
}

void OutputWriter::flush_if_due(bool force) {
  const int64_t now = real_now_ns();
  if (!force && now < next_flush_ns_) return;
  next_flush_ns_ = now + options_.flush_interval_ns;
  if (raw_log_.is_open()) {
    std::string err;
    bool ok = raw_log_.flush(err);
    // fsync costs tens of ms on SD cards: every 10 s (and at exit), for power cuts; a kill only
    // needs the flush to the kernel above.
    if (ok && (force || now >= next_sync_ns_)) {
      next_sync_ns_ = now + 10'000'000'000;
      ok = raw_log_.sync(err);
    }
    if (!ok) raw_log_failed(err);
  }
}

void OutputWriter::drain() {
  // Latency is taken once the batch's lines were handed to the kernel (after fflush).
  std::array<int64_t, OutRing::capacity()> edges{};
  std::size_t n = 0;
  TickRecord record;
  while (n < edges.size() && ring_.pop(record)) {
    write_record(record);
    edges[n++] = record.newest_edge_ns;
  }
  if (n != 0) {
    if (stdout_writer_ && !stdout_writer_->finish() && error_.empty()) error_ = "write error on stdout";
    const int64_t now = clock_.now_ns();
    for (std::size_t i = 0; i < n; ++i) latency_.add(now - edges[i]);
  }
  flush_if_due(false);
}

void OutputWriter::run(const std::atomic<bool>& stop, int wake_fd) {
  while (!stop.load(std::memory_order_acquire)) {
    pollfd pfd{wake_fd, POLLIN, 0};
    const int64_t wait_ns = next_flush_ns_ - real_now_ns();
    const int timeout_ms = wait_ns <= 0 ? 0 : static_cast<int>(wait_ns / 1'000'000) + 1;
    if (::poll(&pfd, 1, timeout_ms) > 0) {
      uint64_t count = 0;
      [[maybe_unused]] const ssize_t r = ::read(wake_fd, &count, sizeof count);
    }
    drain();
  }
  drain();
}

bool OutputWriter::finish(std::string& error) {
  while (ring_.size_approx() != 0) drain();
  flush_if_due(true);
  if (raw_log_.is_open()) {
    std::string err;
    if (!raw_log_.close(err) && error_.empty()) error_ = err;
  }
  if (stdout_writer_ && !stdout_writer_->finish() && error_.empty()) error_ = "write error on stdout";
  if (!error_.empty()) {
    error = error_;
    return false;
  }
  return true;
}

// ================================================================================================
// Daemon

std::string unique_raw_log_path(const std::string& dir) {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char stamp[32];
  std::strftime(stamp, sizeof stamp, "%Y%m%d-%H%M%S", &utc);
  const std::string base = dir + (dir.empty() || dir.back() == '/' ? "" : "/") + "elbowd-" + stamp;
  std::string path = base + ".csv";
  for (int i = 2; ::access(path.c_str(), F_OK) == 0 && i < 1000; ++i) path = base + "-" + std::to_string(i) + ".csv";
  return path;  // RecordingWriter opens it with O_EXCL: a race still never overwrites
}

Daemon::Daemon(Board& board, const DaemonOptions& options)
    : board_(board),
      options_(options),
      status_(std::make_unique<SharedStatus>()),
      acq_ring_(std::make_unique<AcqRing>()),
      out_ring_(std::make_unique<OutRing>()) {
  TrackerParams params;
  params.sample_rate_hz = kTickRate_hz;  // the exact rate the raw log's t steps imply (pairing.hpp)
  params.side = options_.config.side;
  params.heading = options_.config.heading;
  tracker_ = std::make_unique<ElbowTracker>(params);
}

Daemon::~Daemon() = default;

void Daemon::print_summary(const OutputWriter& writer, const TickProcessor& processor) const {
  const SharedStatus& s = *status_;
  const PairingStats& p = processor.pairer().stats();
  std::fprintf(stderr,
               "elbowd: summary (%s board): ticks %llu, missed %llu (processed late %llu), outputs %llu, "
               "samples upper %llu fore %llu, ring drops acquisition %llu output %llu\n",
               board_.kind, static_cast<unsigned long long>(s.ticks.load()),
               static_cast<unsigned long long>(s.missed_ticks.load()),
               static_cast<unsigned long long>(s.caught_up_ticks.load()),
               static_cast<unsigned long long>(s.outputs.load()),
               static_cast<unsigned long long>(s.samples_upper.load()),
               static_cast<unsigned long long>(s.samples_fore.load()),
               static_cast<unsigned long long>(s.acq_dropped.load()),
               static_cast<unsigned long long>(s.out_dropped.load()));
  std::fprintf(stderr,
               "elbowd: pairing: paired %llu, held late %llu, skipped startup %llu stalled %llu gap %llu, "
               "out-of-order %llu, history overflow %llu (aged before the first tick %llu); re-zeros %llu\n",
               static_cast<unsigned long long>(p.paired), static_cast<unsigned long long>(p.held_late),
               static_cast<unsigned long long>(p.skipped_startup), static_cast<unsigned long long>(p.skipped_stalled),
               static_cast<unsigned long long>(p.skipped_gap), static_cast<unsigned long long>(p.rejected_order),
               static_cast<unsigned long long>(p.history_overflow),
               static_cast<unsigned long long>(p.aged_before_first_tick), static_cast<unsigned long long>(s.rezeros.load()));
  const LatencyHistogram& l = writer.latency();
  std::fprintf(stderr, "elbowd: latency data-ready edge -> output line [ms]: p50 %.2f p99 %.2f max %.2f (n = %llu)\n",
               static_cast<double>(l.quantile_ns(0.50)) * 1e-6, static_cast<double>(l.quantile_ns(0.99)) * 1e-6,
               static_cast<double>(l.max_ns()) * 1e-6, static_cast<unsigned long long>(l.count()));
  for (const ImuHardware* h : {&board_.upper, &board_.fore}) {
    const drivers::DriverCounters& c = h->imu->counters();
    std::fprintf(stderr,
                 "elbowd: %s LSM6DSO: state %s, samples %llu, bus errors %llu, re-inits %llu, watchdog re-arms %llu, "
                 "config repairs %llu, saturated %llu%s%s\n",
                 h->label, drivers::to_string(h->imu->state()), static_cast<unsigned long long>(c.samples),
                 static_cast<unsigned long long>(c.bus_errors), static_cast<unsigned long long>(c.reinits),
                 static_cast<unsigned long long>(c.watchdog_rearms), static_cast<unsigned long long>(c.config_repairs),
                 static_cast<unsigned long long>(c.saturated_samples), c.bus_errors ? "; last error: " : "",
                 c.bus_errors ? h->imu->last_error() : "");
  }
  if (writer.options().udp_enabled) {
    std::fprintf(stderr, "elbowd: udp %s:%u: %llu datagrams sent, %llu send errors\n",
                 writer.options().udp_address.c_str(), static_cast<unsigned>(writer.options().udp_port),
                 static_cast<unsigned long long>(writer.rows() - writer.udp_errors()),
                 static_cast<unsigned long long>(writer.udp_errors()));
  }
  for (const std::string& line : recording::rom_text_lines(writer.range_of_motion(), "elbowd: ")) {
    std::fprintf(stderr, "%s\n", line.c_str());
  }
  // The tick thread has been joined: its tracker is ours to read.
  const std::string soft = recording::soft_tissue_text(tracker_->summary(), tracker_->params());
  if (!soft.empty()) std::fprintf(stderr, "elbowd: soft tissue: %s\n", soft.c_str());
  if (!writer.raw_log_path().empty()) {
    std::fprintf(stderr, "elbowd: raw log %s: %llu rows written to it (of %llu output rows)\n",
                 writer.raw_log_path().c_str(), static_cast<unsigned long long>(writer.raw_log_rows_in_file()),
                 static_cast<unsigned long long>(writer.rows()));
  }
}

int Daemon::run() {
  const Config& cfg = options_.config;
  RealtimeParams rt{cfg.realtime_enabled, cfg.realtime_priority, cfg.cpu};
  hal::MonotonicClock& clock = *board_.clock;

  // Signals: blocked in every thread (the mask is inherited), read synchronously from a signalfd
  // by the control loop: nothing runs in a handler.
  sigset_t signals;
  sigemptyset(&signals);
  sigaddset(&signals, SIGINT);
  sigaddset(&signals, SIGTERM);
  sigaddset(&signals, SIGUSR1);
  sigaddset(&signals, SIGPIPE);  // a closed stdout reader: write errors instead of death
  sigaddset(&signals, SIGXFSZ);  // a file-size limit: a write error (EFBIG) instead of death
  sigset_t old_mask;
  pthread_sigmask(SIG_BLOCK, &signals, &old_mask);
  const int sig_fd = signalfd(-1, &signals, SFD_CLOEXEC | SFD_NONBLOCK);
  const int wake_fd = eventfd(0, EFD_CLOEXEC | EFD_NONBLOCK);
  auto cleanup_fds = [&] {
    if (sig_fd >= 0) ::close(sig_fd);
    if (wake_fd >= 0) ::close(wake_fd);
    pthread_sigmask(SIG_SETMASK, &old_mask, nullptr);
  };
  if (sig_fd < 0 || wake_fd < 0) {
    std::fprintf(stderr, "elbowd: signalfd/eventfd: %s\n", std::strerror(errno));
    cleanup_fds();
    return 1;
  }

  std::string error;
  Acquisition acquisition(board_.upper, board_.fore, clock, *acq_ring_, *status_);
  if (!acquisition.start_chips(error)) {
    std::fprintf(stderr, "elbowd: %s\n", error.c_str());
    cleanup_fds();
    return 1;
  }
  std::unique_ptr<HttpServer> http;
  OutputOptions output = options_.output;
  if (options_.http_enabled) {
    http = std::make_unique<HttpServer>(options_.http, *status_);
    if (!http->start(error)) {
      std::fprintf(stderr, "elbowd: %s\n", error.c_str());
      cleanup_fds();
      return 1;
    }
    std::fprintf(stderr, "elbowd: live view on http://%s:%u/\n", options_.http.address.c_str(),
                 static_cast<unsigned>(http->port()));
    output.http = http.get();
  }
  OutputWriter writer(*out_ring_, output, clock, *status_);
  if (!writer.open(error)) {
    std::fprintf(stderr, "elbowd: %s\n", error.c_str());
    cleanup_fds();
    return 1;
  }
  PairingParams pairing;
  pairing.delay_ns = cfg.pairing_delay_ms * 1'000'000;
  pairing.tick_period_ns = board_.timer->period_ns();
  TickProcessor processor(pairing, *tracker_, *acq_ring_, *out_ring_, *status_, wake_fd);

  lock_memory(rt);  // after the big allocations, before the threads; MCL_FUTURE covers their stacks

  std::atomic<bool> stop_acquisition{false};
  std::atomic<bool> stop_tick{false};
  std::atomic<bool> stop_writer{false};
  RtThread writer_thread, tick_thread, acq_thread;
  const int64_t first_tick_ns = board_.first_tick_ns;
  const int64_t period_ns = board_.timer->period_ns();
  bool ok = writer_thread.start("elbowd-writer", rt, false, [&] { writer.run(stop_writer, wake_fd); }, error);
  ok = ok && tick_thread.start("elbowd-tick", rt, true, [&] {
    while (!stop_tick.load(std::memory_order_acquire)) {
      const uint64_t expirations = board_.timer->wait();
      if (expirations == 0) {
        // Timer error: back off one period so a broken timer cannot spin a SCHED_FIFO thread.
        clock.sleep_until_ns(clock.now_ns() + period_ns);
        continue;
      }
      processor.on_timer(first_tick_ns, period_ns, expirations);
    }
  }, error);
  RealtimeParams acq_rt = rt;
  acq_rt.priority = rt.priority < 98 ? rt.priority + 1 : rt.priority;
  ok = ok && acq_thread.start("elbowd-acq", acq_rt, true, [&] { acquisition.run(stop_acquisition); }, error);
  if (!ok) std::fprintf(stderr, "elbowd: %s\n", error.c_str());
  report_realtime_problems();  // the one fallback warning, naming everything that was not permitted

  // ---- control loop -----------------------------------------------------------------------------
  Debouncer debouncer({cfg.debounce_ms * 1'000'000});
  bool led_on = false;
  bool led_known = false;
  bool fault_reported = false;
  bool scale_reported[2] = {false, false};
  const int64_t duration_ns = static_cast<int64_t>(std::llround(options_.duration_s * 1e9));
  const int64_t stop_at_ns = first_tick_ns + duration_ns;
  int exit_code = ok ? 0 : 1;
  while (ok) {
    pollfd pfd{sig_fd, POLLIN, 0};
    ::poll(&pfd, 1, 10);  // 10 ms: button sampling and LED timing resolution
    signalfd_siginfo info{};
    bool stop = false;
    while (::read(sig_fd, &info, sizeof info) == static_cast<ssize_t>(sizeof info)) {
      if (info.ssi_signo == SIGUSR1) {
        status_->rezero_requested.store(true, std::memory_order_release);
        std::fprintf(stderr, "elbowd: SIGUSR1: re-zero requested\n");
      } else if (info.ssi_signo == SIGINT || info.ssi_signo == SIGTERM) {
        stop = true;
      }
    }
    if (stop) break;
    const int64_t now = clock.now_ns();
    if (board_.button) {
      hal::EdgeEvent ev;
      while (board_.button->wait_edge(0, ev) == hal::EdgeEventSource::Wait::event) {
        debouncer.update(board_.button->level(), ev.t_ns);  // every edge restarts the stability timer
      }
      if (debouncer.update(board_.button->level(), now)) {
        status_->rezero_requested.store(true, std::memory_order_release);
        std::fprintf(stderr, "elbowd: button: re-zero requested\n");
      }
    }
    const bool fault = status_->sensor_fault.load(std::memory_order_relaxed) ||
                       status_->stream_stalled.load(std::memory_order_relaxed);
    if (fault && !fault_reported) {
      const char* why = acquisition.fault_text();
      std::fprintf(stderr, "elbowd: fault: %s\n", *why ? why : "no samples paired for 0.5 s (a sensor stalled)");
    }
    fault_reported = fault;
    for (int i = 0; i < 2; ++i) {
      const int permille = status_->scale_mismatch_permille[i].load(std::memory_order_relaxed);
      if (permille == 0 || scale_reported[i]) continue;
      scale_reported[i] = true;
      const ImuHardware& h = i == 0 ? board_.upper : board_.fore;
      std::fprintf(stderr,
                   "elbowd: %s %s: |acc| at rest reads %.2f g, expected 1 g: the chip is not the configured variant "
                   "(LSM6DSO, LSM6DSOX and LSM6DSO32 all read WHO_AM_I 0x6c); check imu.%s.variant\n",
                   h.label, h.imu->variant().name, permille * 1e-3, h.label);
    }
    if (board_.led) {
      const auto state = static_cast<TrackerState>(status_->tracker_state.load(std::memory_order_relaxed));
      const bool output_fault = status_->output_fault.load(std::memory_order_relaxed);
      const bool level = led_level(led_mode(state, fault || output_fault), now);
      if (!led_known || level != led_on) {
        board_.led->set(level);
        led_on = level;
        led_known = true;
      }
    }
    if (duration_ns > 0 && now >= stop_at_ns) break;
  }

  // ---- shutdown: producers first, then the writer drains and flushes everything -----------------
  stop_acquisition.store(true, std::memory_order_release);
  acq_thread.join();
  stop_tick.store(true, std::memory_order_release);
  tick_thread.join();
  stop_writer.store(true, std::memory_order_release);
  writer_thread.join();
  if (http) http->stop();
  if (!writer.finish(error)) {
    std::fprintf(stderr, "elbowd: output: %s\n", error.c_str());
    exit_code = 1;
  }
  if (board_.led) board_.led->set(false);
  if (options_.print_summary) print_summary(writer, processor);
  if (http && options_.print_summary) std::fprintf(stderr, "%s\n", http->summary_line().c_str());
  cleanup_fds();
  return exit_code;
}

}  // namespace elbowcal::firmware
