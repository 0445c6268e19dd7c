#include "elbowcal/firmware/pairing.hpp"

#include <limits>

namespace elbowcal::firmware {

ImuSample interpolate(const ImuSample& a, const ImuSample& b, double w) {
  ImuSample out;
  // a + w (b - a), written out per component so the arithmetic is the same on every target.
  out.gyr_rad_s = a.gyr_rad_s + w * (b.gyr_rad_s - a.gyr_rad_s);
  out.acc_m_s2 = a.acc_m_s2 + w * (b.acc_m_s2 - a.acc_m_s2);
  if (a.has_mag && b.has_mag) {
    out.mag = a.mag + w * (b.mag - a.mag);
    out.has_mag = true;
  } else {
    const ImuSample& nearer = (w < 0.5) ? a : b;
    out.mag = nearer.mag;
    out.has_mag = nearer.has_mag;
  }
  return out;
}

int64_t ImuStream::newest_ns() const {
  return count_ == 0 ? std::numeric_limits<int64_t>::min() : at(count_ - 1).t_ns;
}

void ImuStream::drop_front(std::size_t n) {
  first_ = (first_ + n) % kHistory;
  count_ -= n;
}

bool ImuStream::push(const TimedImuSample& s, PairingStats& stats) {
  if (count_ > 0 && s.t_ns <= newest_ns()) {
    ++stats.rejected_order;
    return false;
  }
  if (count_ == kHistory) {
    drop_front(1);
    ++(resampled_ ? stats.history_overflow : stats.aged_before_first_tick);
  }
  buf_[(first_ + count_) % kHistory] = s;
  ++count_;
  return true;
}

ImuStream::Resample ImuStream::resample(int64_t tau_ns, const PairingParams& params, ImuSample& out,
                                        int64_t& newest_used_ns) {
  resampled_ = true;
  if (count_ == 0 || tau_ns < at(0).t_ns) return Resample::startup;
  // Latest sample at or before tau (the history is time-ordered and short: a linear scan).
  std::size_t i = 0;
  while (i + 1 < count_ && at(i + 1).t_ns <= tau_ns) ++i;
  // Everything before i is older than the bracket and never needed again (tau only grows).
  drop_front(i);
  const TimedImuSample& a = at(0);
  if (count_ == 1) {
    // The sample after tau has not arrived yet: hold the newest (no extrapolation), briefly.
    if (tau_ns - a.t_ns > params.max_hold_ns) return Resample::stalled;
    out = a.imu;
    newest_used_ns = a.t_ns;
    return Resample::held_late;
  }
  const TimedImuSample& b = at(1);
  if (b.t_ns - a.t_ns > params.max_gap_ns) return Resample::gap;
  const double w = static_cast<double>(tau_ns - a.t_ns) / static_cast<double>(b.t_ns - a.t_ns);
  out = interpolate(a.imu, b.imu, w);
  newest_used_ns = b.t_ns;
  return Resample::interpolated;
}

PairResult Pairer::pair(int64_t tick_ns, PairedSample& out, int64_t& newest_edge_ns) {
  const int64_t tau_ns = tick_ns - params_.delay_ns;
  if (!have_epoch_) {
    epoch_ns_ = tau_ns;
    have_epoch_ = true;
  }
  int64_t newest_upper = 0;
  int64_t newest_fore = 0;
  const ImuStream::Resample ru = upper_.resample(tau_ns, params_, out.upper, newest_upper);
  const ImuStream::Resample rf = fore_.resample(tau_ns, params_, out.fore, newest_fore);
  auto usable = [](ImuStream::Resample r) {
    return r == ImuStream::Resample::interpolated || r == ImuStream::Resample::held_late;
  };
  if (!usable(ru) || !usable(rf)) {
    // Report the most serious reason of the two.
    auto is = [&](ImuStream::Resample r) { return ru == r || rf == r; };
    if (is(ImuStream::Resample::stalled)) {
      ++stats_.skipped_stalled;
      return PairResult::stalled;
    }
    if (is(ImuStream::Resample::gap)) {
      ++stats_.skipped_gap;
      return PairResult::gap;
    }
    ++stats_.skipped_startup;
    return PairResult::startup;
  }
  if (ru == ImuStream::Resample::held_late) ++stats_.held_late;
  if (rf == ImuStream::Resample::held_late) ++stats_.held_late;
  // Tick number since the epoch (ticks come from an absolute schedule; round anyway).
  const int64_t k = (tau_ns - epoch_ns_ + params_.tick_period_ns / 2) / params_.tick_period_ns;
  out.t_s = static_cast<double>(k) * kTickStep_s;
  newest_edge_ns = newest_upper > newest_fore ? newest_upper : newest_fore;
  ++stats_.paired;
  return PairResult::paired;
}

}  // namespace elbowcal::firmware
