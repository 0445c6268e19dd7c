// Pairing of the two IMUs' sample streams onto the common 100 Hz tick.
//
// The chips sample at a nominal 104 Hz, each on its own oscillator (ST specify the ODR to about
// +-1..2 %), so their samples never line up with each other or with the tick. At every tick time T
// the pairer resamples BOTH streams at the same instant tau = T - delay by linear interpolation
// between the two samples that bracket tau (see docs/firmware.md, "Pairing"). The delay is chosen
// longer than one chip period plus the acquisition latency, so that on time the sample after tau
// has always arrived: no extrapolation is needed in normal operation.
//
// Everything here is fixed-size and allocation-free; it runs on the tick thread only.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

#include "elbowcal/types.hpp"

namespace elbowcal::firmware {

/// One IMU sample as delivered by the acquisition thread.
struct TimedImuSample {
  int64_t t_ns = 0;   ///< kernel timestamp of the data-ready edge [ns, CLOCK_MONOTONIC or sim clock]
  ImuSample imu;      ///< SI units, sensor frame
};

/// The time step written as t between consecutive ticks [s]: 0.01 s rounded to a multiple of 2^-36
/// (relative error 5e-10). Every t = k * kTickStep_s is then exact in double up to k = 2^23 (23 h),
/// so every difference of consecutive t is exactly kTickStep_s, and a replay that estimates the rate
/// as 1 / median(dt) gets exactly kTickRate_hz, the rate elbowd gives the tracker (bit-identical replay).
inline constexpr double kTickStep_s = 687194767.0 / 68719476736.0;  // 687194767 * 2^-36
inline constexpr double kTickRate_hz = 1.0 / kTickStep_s;

struct PairingParams {
  int64_t tick_period_ns = 10'000'000;  ///< tick period [ns]; t_s advances kTickStep_s per period
  int64_t delay_ns = 15'000'000;     ///< resample at tau = tick - delay [ns]; default 15 ms (> 9.6 ms period + latency)
  int64_t max_gap_ns = 40'000'000;   ///< longest gap between two samples still bridged by interpolation [ns]; default 40 ms
  int64_t max_hold_ns = 25'000'000;  ///< how far past its newest sample an IMU may be held (a late sample) [ns]; default 25 ms
};

/// Counters for the status report (all since construction).
struct PairingStats {
  uint64_t paired = 0;          ///< ticks that produced a PairedSample
  uint64_t held_late = 0;       ///< IMU-ticks where the sample after tau had not arrived: newest sample held
  uint64_t skipped_startup = 0; ///< ticks before both streams had a sample at or before tau
  uint64_t skipped_stalled = 0; ///< ticks skipped because an IMU's newest sample was older than max_hold
  uint64_t skipped_gap = 0;     ///< ticks skipped because the bracketing samples were further apart than max_gap
  uint64_t rejected_order = 0;  ///< samples rejected because their time did not increase
  uint64_t history_overflow = 0;///< samples discarded because the history was full (tick thread far behind)
  /// Samples that aged out of the history before the first tick resampled it (the first tick comes
  /// later than the first samples by design): not a loss, counted apart from history_overflow.
  uint64_t aged_before_first_tick = 0;
};

enum class PairResult : uint8_t { paired, startup, stalled, gap };

/// The recent history of one IMU and resampling at an instant.
class ImuStream {
 public:
  static constexpr std::size_t kHistory = 16;  ///< samples kept [count]; 150 ms at 104 Hz

  enum class Resample : uint8_t { interpolated, held_late, startup, stalled, gap };

  /// Appends a sample; false (and not stored) when its time does not increase.
  bool push(const TimedImuSample& s, PairingStats& stats);
  /// Value at tau_ns. On interpolated or held_late, out is written and newest_used_ns is the edge time
  /// of the latest sample that contributed.
  Resample resample(int64_t tau_ns, const PairingParams& params, ImuSample& out, int64_t& newest_used_ns);
  std::size_t size() const { return count_; }
  /// Edge time of the newest sample, or INT64_MIN when empty.
  int64_t newest_ns() const;

 private:
  const TimedImuSample& at(std::size_t i) const { return buf_[(first_ + i) % kHistory]; }
  void drop_front(std::size_t n);

  std::array<TimedImuSample, kHistory> buf_{};
  std::size_t first_ = 0;  ///< index of the oldest sample in buf_
  std::size_t count_ = 0;  ///< samples stored
  bool resampled_ = false; ///< resample() has been called: from then on a full history is an overflow
};

/// Linear interpolation a + w (b - a) of every field; mag only when both have it (else the nearer).
ImuSample interpolate(const ImuSample& a, const ImuSample& b, double w);

/// Pairs the upper-arm and forearm streams at tick times.
class Pairer {
 public:
  explicit Pairer(const PairingParams& params = {}) : params_(params) {}

  void push_upper(const TimedImuSample& s) { upper_.push(s, stats_); }
  void push_fore(const TimedImuSample& s) { fore_.push(s, stats_); }

  /// Resamples both streams at tick_ns - delay. On PairResult::paired, out.t_s = k * kTickStep_s
  /// with k the number of tick periods since the first tick, and newest_edge_ns the latest edge used
  /// by either IMU.
  PairResult pair(int64_t tick_ns, PairedSample& out, int64_t& newest_edge_ns);

  const PairingStats& stats() const { return stats_; }
  const PairingParams& params() const { return params_; }
  /// Fixes t = 0 at tick_ns - delay (the first scheduled tick), so that t counts tick periods from
  /// the schedule's start even when the first ticks produce no pair. No effect after the first pair().
  void set_epoch_tick(int64_t tick_ns) {
    if (!have_epoch_) {
      epoch_ns_ = tick_ns - params_.delay_ns;
      have_epoch_ = true;
    }
  }
  /// tau of the first tick [ns].
  int64_t epoch_ns() const { return epoch_ns_; }

 private:
  PairingParams params_;
  PairingStats stats_;
  ImuStream upper_;
  ImuStream fore_;
  bool have_epoch_ = false;
  int64_t epoch_ns_ = 0;
};

}  // namespace elbowcal::firmware
