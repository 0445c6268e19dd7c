// elbowd's data path and threads (docs/firmware.md):
//
//   acquisition thread (SCHED_FIFO prio+1)     tick thread (SCHED_FIFO prio)        writer thread (normal)
//   wait_any_edge(INT1 upper, INT1 fore)  -->  100 Hz PeriodicTimer (absolute)  -->  output CSV/JSON on stdout
//   driver burst read, stamp = edge time  ring  drain, Pairer (resample), ElbowTracker  ring  UDP datagram (JSON)
//   never blocks on the consumer          AcqRing  never allocates, no I/O, no locks   OutRing raw log (recording CSV),
//                                                                                    flushed every <= 1 s
//   control thread (main): signalfd (SIGTERM/SIGINT stop, SIGUSR1 re-zero), button debounce, LED.
//
// Only the acquisition thread touches the buses and the data-ready lines; only the tick thread
// touches the tracker; the control thread talks to them through atomics.
#pragma once

#include <array>
#include <atomic>
#include <cstdint>
#include <cstdio>
#include <memory>
#include <string>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/config.hpp"
#include "elbowcal/firmware/http_server.hpp"
#include "elbowcal/firmware/latency.hpp"
#include "elbowcal/firmware/pairing.hpp"
#include "elbowcal/firmware/realtime.hpp"
#include "elbowcal/firmware/spsc_ring.hpp"
#include "elbowcal/recording/output_csv.hpp"
#include "elbowcal/recording/recording_writer.hpp"
#include "elbowcal/range_of_motion.hpp"
#include "elbowcal/tracker.hpp"

namespace elbowcal::firmware {

/// One sample from the acquisition thread.
struct AcqRecord {
  uint8_t imu = 0;          ///< 0 = upper (IMU1), 1 = fore (IMU2)
  TimedImuSample sample;
};
/// 64 samples = about 300 ms of both IMUs: the tick may be late by that much before drops.
using AcqRing = SpscRing<AcqRecord, 64>;

/// One tick's result, handed to the writer thread.
struct TickRecord {
  PairedSample input;         ///< exactly what the tracker consumed (the raw log row)
  TrackerOutput output;       ///< what it returned
  int64_t tick_ns = 0;        ///< scheduled tick time (clock) [ns]
  int64_t newest_edge_ns = 0; ///< latest data-ready edge that contributed to `input` [ns]
  bool rezeroed = false;      ///< request_rezero() was called just before this tick
};
/// 256 records = 2.56 s of output: a slow stdout reader or SD card stalls that long before drops.
using OutRing = SpscRing<TickRecord, 256>;

/// Counters shared between the threads (written by one thread each, read by the control thread).
struct SharedStatus {
  std::atomic<uint8_t> tracker_state{static_cast<uint8_t>(TrackerState::zeroing)};
  std::atomic<bool> sensor_fault{false};          ///< a driver is in fault (acquisition thread)
  std::atomic<bool> stream_stalled{false};        ///< no pair for 0.5 s (tick thread)
  std::atomic<bool> output_fault{false};          ///< the raw log failed to write (writer thread): LED fault
  std::atomic<bool> rezero_requested{false};      ///< set by control, consumed by the tick
  std::atomic<uint64_t> ticks{0};                 ///< timer expirations handled
  std::atomic<uint64_t> missed_ticks{0};          ///< expirations beyond the first per wait()
  std::atomic<uint64_t> caught_up_ticks{0};       ///< missed ticks still processed late (history allowed)
  std::atomic<uint64_t> outputs{0};               ///< tracker ticks run
  std::atomic<uint64_t> acq_dropped{0};           ///< samples lost because AcqRing was full
  std::atomic<uint64_t> out_dropped{0};           ///< tick records lost because OutRing was full
  std::atomic<uint64_t> samples_upper{0};         ///< samples acquired from IMU1
  std::atomic<uint64_t> samples_fore{0};          ///< samples acquired from IMU2
  std::atomic<uint64_t> acq_wait_errors{0};       ///< wait_any_edge errors
  std::atomic<uint64_t> rezeros{0};               ///< re-zero requests applied
  std::atomic<int64_t> last_output_clock_ns{0};   ///< clock time of the newest tick with an output
  /// |acc| at rest / g in 1/1000 when an IMU's scale check found a mismatch (0: none; acquisition)
  std::atomic<int> scale_mismatch_permille[2] = {0, 0};
};

// ------------------------------------------------------------------------------------------------
// Acquisition: owns the buses and lines while running.

class Acquisition {
 public:
  Acquisition(ImuHardware& upper, ImuHardware& fore, const hal::MonotonicClock& clock, AcqRing& ring,
              SharedStatus& status);
  /// Probe, reset and configure every chip (bounded retries). False with error naming the chip.
  bool start_chips(std::string& error);
  /// One wait for the next data-ready edge (up to timeout_ns), its burst read and push, then the
  /// drivers' service(). Never blocks on the consumer.
  void step(int64_t timeout_ns);
  /// Runs step() until stop is set.
  void run(const std::atomic<bool>& stop);
  /// The first error text of a driver that is in fault now ("" if none).
  const char* fault_text() const;

 private:
  void read_imu(int which, int64_t edge_ns);
  ImuHardware* imus_[2];
  const hal::MonotonicClock& clock_;
  AcqRing& ring_;
  SharedStatus& status_;
  std::array<ImuSample, 2> held_mag_{};   ///< newest magnetometer reading per IMU (sample-and-hold)
  std::array<bool, 2> have_mag_{};        ///< a magnetometer reading exists
};

// ------------------------------------------------------------------------------------------------
// The tick: drain, pair, track, hand over. No allocation, no I/O, no locks.

class TickProcessor {
 public:
  /// wake_fd: an eventfd written after each handed-over record (-1: none).
  TickProcessor(const PairingParams& pairing, ElbowTracker& tracker, AcqRing& acq, OutRing& out,
                SharedStatus& status, int wake_fd = -1);
  /// Processes the tick scheduled at tick_ns (clock time). Returns true when a record was handed over.
  bool tick(int64_t tick_ns);
  /// Handles one timer wake-up reporting `expirations` (>= 1) for the tick k = last + expirations:
  /// the missed ticks are processed late while the pairing history still covers them (at most
  /// kMaxCatchUp), so the output stays a uniform 100 Hz series.
  void on_timer(int64_t first_tick_ns, int64_t period_ns, uint64_t expirations);
  const Pairer& pairer() const { return pairer_; }
  uint64_t stall_ticks() const { return stall_ticks_; }

  static constexpr uint64_t kMaxCatchUp = 8;  ///< late ticks processed per wake-up [count]

 private:
  Pairer pairer_;
  ElbowTracker& tracker_;
  AcqRing& acq_;
  OutRing& out_;
  SharedStatus& status_;
  int wake_fd_;
  uint64_t tick_index_ = 0;        ///< expirations seen so far (the next tick is number tick_index_)
  uint64_t stall_ticks_ = 0;       ///< consecutive ticks without a pair
  bool rezero_pending_ = false;
};

// ------------------------------------------------------------------------------------------------
// Outputs, on the writer thread.

struct OutputOptions {
  StdoutFormat stdout_format = StdoutFormat::csv;  ///< output CSV, JSON lines or nothing
  std::FILE* stdout_stream = stdout;               ///< where the stdout output goes (tests: a file)
  bool full_precision = false;                     ///< shortest round-trip numbers
  bool udp_enabled = false;
  std::string udp_address = "127.0.0.1";
  uint16_t udp_port = 9870;
  std::string raw_log_path;                        ///< "" = no raw log; must not exist
  /// raw_log_path came from unique_raw_log_path(): if another instance creates it first (the same
  /// second), the next free name is taken ("-2", "-3", ... before ".csv") instead of giving up.
  bool raw_log_path_automatic = false;
  bool raw_log_mag_upper = false;                  ///< raw log has mag1_* columns
  bool raw_log_mag_fore = false;                   ///< raw log has mag2_* columns
  std::vector<std::string> raw_log_comments;       ///< "# ..." lines before the header
  int64_t flush_interval_ns = 500'000'000;         ///< raw log flush period [ns] (<= 1 s)
  HttpServer* http = nullptr;                      ///< the live view, fed each row (set by Daemon::run)
};

class OutputWriter {
 public:
  OutputWriter(OutRing& ring, const OutputOptions& options, const hal::MonotonicClock& clock,
               SharedStatus& status);
  ~OutputWriter();
  /// Creates the raw log (never overwriting), the UDP socket, and writes the CSV header.
  bool open(std::string& error);
  /// Writes every queued record; flushes the raw log when its interval has passed.
  void drain();
  /// Waits on wake_fd (and the flush deadline) and drains until stop is set, then drains once more.
  void run(const std::atomic<bool>& stop, int wake_fd);
  /// Final flush, sync and close. False with error if anything failed during the run.
  bool finish(std::string& error);

  const LatencyHistogram& latency() const { return latency_; }
  /// The range of motion over every output row so far (writer thread; read it after run()).
  RangeOfMotionSummary range_of_motion() const { return rom_->summary(); }
  uint64_t rows() const { return rows_; }
  uint64_t udp_errors() const { return udp_errors_; }
  /// Raw-log rows that reached the file (the rest of rows() was buffered or lost to a write failure).
  uint64_t raw_log_rows_in_file() const { return raw_log_.rows_in_file(); }
  /// The raw log actually opened (an automatic name may have moved on to a free suffix).
  const std::string& raw_log_path() const { return options_.raw_log_path; }
  const OutputOptions& options() const { return options_; }

 private:
  void write_record(const TickRecord& record);
  void raw_log_failed(const std::string& err);
  void report_udp_errors(int err);
  void flush_if_due(bool force);

  OutRing& ring_;
  OutputOptions options_;
  const hal::MonotonicClock& clock_;
  SharedStatus& status_;
  std::unique_ptr<recording::OutputCsvWriter> stdout_writer_;
  std::unique_ptr<recording::OutputCsvWriter> udp_formatter_;
  recording::RecordingWriter raw_log_;
  int udp_fd_ = -1;
  std::array<unsigned char, 16> udp_addr_{};  ///< sockaddr_in
  LatencyHistogram latency_;
  std::unique_ptr<RangeOfMotion> rom_;         ///< allocated once at construction (288 KB of histogram)
  uint64_t rows_ = 0;
  uint64_t udp_errors_ = 0;
  int64_t next_flush_ns_ = 0;
  int64_t next_sync_ns_ = 0;
  std::string error_;                          ///< first output error (sticky)
  int64_t next_udp_report_ns_ = 0;             ///< UDP send errors are reported at most every 10 s
  uint64_t udp_errors_reported_ = 0;           ///< udp_errors_ at the last report
};

// ------------------------------------------------------------------------------------------------
// The daemon: wires everything and runs the control loop on the calling thread.

struct DaemonOptions {
  Config config;
  OutputOptions output;
  double duration_s = 0.0;   ///< stop after this much clock time [s]; 0 = until SIGTERM/SIGINT
  bool print_summary = true; ///< counters and latency figures on stderr at exit
  bool http_enabled = false; ///< serve the live view (docs/live-view.md)
  HttpOptions http;
};

class Daemon {
 public:
  Daemon(Board& board, const DaemonOptions& options);
  ~Daemon();
  /// Runs until a stop signal (or the duration). Returns the process exit code (0 = clean).
  int run();
  const SharedStatus& status() const { return *status_; }

 private:
  void print_summary(const OutputWriter& writer, const TickProcessor& processor) const;
  Board& board_;
  DaemonOptions options_;
  std::unique_ptr<SharedStatus> status_;
  std::unique_ptr<AcqRing> acq_ring_;
  std::unique_ptr<OutRing> out_ring_;
  std::unique_ptr<ElbowTracker> tracker_;
};

/// A unique raw-log path in dir: elbowd-YYYYMMDD-HHMMSS.csv (then -2, -3, ... if taken).
std::string unique_raw_log_path(const std::string& dir);

}  // namespace elbowcal::firmware
