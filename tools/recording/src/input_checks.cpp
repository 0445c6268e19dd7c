#include "elbowcal/recording/input_checks.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>

#include "elbowcal/recording/output_csv.hpp"

namespace elbowcal::recording {

namespace {

/// A block of the gravity-agreement test lasts this long [s] ...
/// Two block lengths [s]: short ones see the forearm's quick tilts with little linear acceleration in
/// between, long ones average real sensors' noise and vibration; a flip shown by either counts.
constexpr double kBlock_s[InputChecks::kScales] = {0.05, 0.1, 0.25};
/// ... and counts when the tilt changed by more than this, measured or predicted [rad].
constexpr double kBlockMinTilt_rad = 0.03;
/// Blocks needed before the agreement test says anything.
constexpr uint64_t kMinBlocks = 10;
/// A block's end counts when |acc| is within this fraction of the IMU's |acc| at rest (the probe's
/// median): less linear acceleration in the measured direction.
constexpr double kQuietAccFraction = 0.1;
/// Gyro/tilt gain beyond which the gyro is not in the unit given (57.3 for deg/s read as rad/s).
constexpr double kGainUnitMismatch = 10.0;
/// The unit test needs at least this agreement (deg/s read as rad/s keeps the direction: about 0.9).
constexpr double kUnitMinAgreement = 0.5;
/// A sign hypothesis other than "as read" must agree at least this well ...
constexpr double kFlipMinAgreement = 0.6;
/// ... and by this much better than "as read".
constexpr double kFlipMinMargin = 0.2;
/// |acc| median outside [1 - x, 1 + x] g is a scale warning.
constexpr double kAccScaleTolerance = 0.2;
/// Probe: a median |acc| in this range [m/s^2 as read] looks like g.
constexpr double kAccLooksLikeG_lo = 0.5;
constexpr double kAccLooksLikeG_hi = 2.0;
/// Values beyond this do not enter the agreement test (1e308 would overflow its sums).
constexpr double kAgreementMaxValue = 1e6;
/// The gyro's 99th percentile |w| beyond which the rates look like deg/s [rad/s, as read].
constexpr double kGyroP99DegPerSecond = 35.0;
/// |w| histogram: bin width and range [rad/s]; rows needed for the percentile.
constexpr double kGyroBin_rad_s = 0.25;
constexpr std::size_t kGyroBins = 800;
constexpr uint64_t kMinGyroRows = 100;
/// |acc| histogram: bin width and range [m/s^2].
constexpr double kAccBin_m_s2 = 0.05;
constexpr std::size_t kAccBins = 8000;

const char* const kHypothesisNames[GravityAgreement::kHypotheses] = {"as_read", "x_negated", "y_negated",
                                                                     "z_negated"};

Vec3 flipped(const Vec3& v, int h) {
  Vec3 out = v;
  if (h > 0) out[h - 1] = -out[h - 1];
  return out;
}

std::string num(const char* format, double v) {
  if (!std::isfinite(v)) return "n/a";
  char buf[64];
  std::snprintf(buf, sizeof buf, format, v);
  return buf;
}

std::string shortest_or_null(double v) {
  std::string s;
  if (!append_shortest(s, v)) return "null";
  return s;
}

std::string imu_name(int imu) { return imu == 0 ? "IMU1" : "IMU2"; }
std::string acc_prefix(int imu) { return imu == 0 ? "acc1_" : "acc2_"; }

double median_of(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

}  // namespace

const char* to_string(GyroUnit u) { return u == GyroUnit::deg_s ? "deg/s" : "rad/s"; }
const char* to_string(AccUnit u) { return u == AccUnit::g ? "g" : "m/s2"; }
const char* to_string(TimeUnit u) { return u == TimeUnit::ms ? "ms" : u == TimeUnit::us ? "us" : "s"; }

bool parse_unit(const std::string& text, GyroUnit& out) {
  if (text == "rad/s") out = GyroUnit::rad_s;
  else if (text == "deg/s") out = GyroUnit::deg_s;
  else return false;
  return true;
}
bool parse_unit(const std::string& text, AccUnit& out) {
  if (text == "m/s2") out = AccUnit::m_s2;
  else if (text == "g") out = AccUnit::g;
  else return false;
  return true;
}
bool parse_unit(const std::string& text, TimeUnit& out) {
  if (text == "s") out = TimeUnit::s;
  else if (text == "ms") out = TimeUnit::ms;
  else if (text == "us") out = TimeUnit::us;
  else return false;
  return true;
}

void apply_units(const InputUnits& units, RecordingRow& row) {
  if (units.time != TimeUnit::s && row.t_finite) row.sample.t_s *= units.time == TimeUnit::ms ? 1e-3 : 1e-6;
  if (units.gyro == GyroUnit::deg_s) {
    row.sample.upper.gyr_rad_s *= kRadPerDeg;
    row.sample.fore.gyr_rad_s *= kRadPerDeg;
  }
  if (units.acc == AccUnit::g) {
    row.sample.upper.acc_m_s2 *= kStandardGravity_m_s2;
    row.sample.fore.acc_m_s2 *= kStandardGravity_m_s2;
  }
}

const char* beyond_full_scale(const PairedSample& s) {
  static const char* const kNames[4][3] = {{"gyr1_x", "gyr1_y", "gyr1_z"},
                                           {"acc1_x", "acc1_y", "acc1_z"},
                                           {"gyr2_x", "gyr2_y", "gyr2_z"},
                                           {"acc2_x", "acc2_y", "acc2_z"}};
  const Vec3* values[4] = {&s.upper.gyr_rad_s, &s.upper.acc_m_s2, &s.fore.gyr_rad_s, &s.fore.acc_m_s2};
  for (int g = 0; g < 4; ++g) {
    const double limit = g % 2 == 0 ? kGyroFullScale_rad_s : kAccFullScale_m_s2;
    for (int k = 0; k < 3; ++k) {
      if (!(std::abs((*values[g])[k]) <= limit)) return kNames[g][k];
    }
  }
  return nullptr;
}

double GravityAgreement::agreement(int h) const {
  const double denominator = std::sqrt(predicted2[static_cast<std::size_t>(h)] * measured2);
  return denominator > 0.0 ? dot[static_cast<std::size_t>(h)] / denominator : 0.0;
}

double GravityAgreement::gain(int h) const {
  const double d = dot[static_cast<std::size_t>(h)];
  return d > 0.0 ? std::sqrt(predicted2[static_cast<std::size_t>(h)] / measured2) : 0.0;
}

int GravityAgreement::best() const {
  int b = 0;
  for (int h = 1; h < kHypotheses; ++h) {
    if (agreement(h) > agreement(b)) b = h;
  }
  return b;
}

ImuOrder imu_order(const ImuOrderInput& in) {
  ImuOrder o;
  if (!in.zero_pose_taken || !in.axes_valid || !in.axes_converged) return o;
  const double along_fore = std::abs(in.pronation_axis_fore.normalized().dot(in.acc_dir_fore.normalized()));
  const double along_upper = std::abs(in.flexion_axis_upper.normalized().dot(in.acc_dir_upper.normalized()));
  if (!std::isfinite(along_fore) || !std::isfinite(along_upper)) return o;
  o.tested = true;
  o.score = along_fore - along_upper;
  o.verdict = o.score >= kImuOrderMinScore ? "as_labelled" : o.score <= -kImuOrderMinScore ? "swapped" : "unclear";
  return o;
}

void InputChecks::warn(const char* check, std::string message) {
  warnings_.push_back(InputWarning{check, std::move(message)});
}

std::string InputChecks::check_probe(const std::vector<RecordingRow>& rows, double median_period_s,
                                     std::size_t differences, const std::string& name) {
  if (differences > 0 && std::isfinite(median_period_s) && median_period_s > 0.0) median_period_s_ = median_period_s;
  for (int imu = 0; imu < 2; ++imu) {
    std::vector<double> norms;
    for (const RecordingRow& r : rows) {
      if (r.sample_finite) norms.push_back((imu == 0 ? r.sample.upper : r.sample.fore).acc_m_s2.norm());
    }
    const double m = median_of(norms);
    acc_reference_m_s2_[static_cast<std::size_t>(imu)] = std::isfinite(m) && m > 0.0 ? m : kStandardGravity_m_s2;
  }
  if (differences > 0 && median_period_s > kMaxPlausiblePeriod_s) {
    std::string text = name + ": t steps by a median of " + num("%g", median_period_s) + " (read as " +
                       to_string(units_.time) + ") over the first " + std::to_string(differences) +
                       " time differences, a sample rate of " + num("%.3f", 1.0 / median_period_s) + " Hz";
    if (!units_.time_given) {
      const bool micro = median_period_s >= 1000.0 * kMaxPlausiblePeriod_s;
      text += micro ? ": t looks like microseconds, not seconds; give --time-unit us"
                    : ": t looks like milliseconds, not seconds; give --time-unit ms";
    } else {
      text += ": implausible for an IMU recording; check --time-unit";
    }
    return text;
  }
  if (differences > 0 && median_period_s < 1e-4) {
    warn("time_unit", name + ": the sample rate " + num("%.0f", 1.0 / median_period_s) +
                          " Hz is implausibly high for an IMU recording: is t in " + to_string(units_.time) +
                          "? (--time-unit s|ms|us)");
  }
  for (int imu = 0; imu < 2 && !units_.acc_given; ++imu) {
    std::vector<double> norms;
    for (const RecordingRow& r : rows) {
      if (r.sample_finite) norms.push_back((imu == 0 ? r.sample.upper : r.sample.fore).acc_m_s2.norm());
    }
    const double m = median_of(norms);
    if (m >= kAccLooksLikeG_lo && m <= kAccLooksLikeG_hi) {
      return name + ": " + imu_name(imu) + " |acc| has a median of " + num("%.3f", m) + " over the first " +
             std::to_string(norms.size()) + " rows, about 1 rather than 9.81: the accelerometers look like g, "
             "not m/s^2; give --acc-unit g (or --acc-unit m/s2 if they are m/s^2)";
    }
  }
  return {};
}

void InputChecks::note_gap(const RecordingRow& row) {
  ++gap_count_;
  if (gaps_.size() < kMaxListedGaps) gaps_.push_back(TimeGap{row.line, last_t_s_, row.sample.t_s});
}

bool InputChecks::add_row(RecordingRow& row) {
  bool gap = false;
  double dt = 0.0;
  if (row.t_finite) {
    if (have_t_) {
      dt = row.sample.t_s - last_t_s_;
      gap = dt > std::max(kGapMin_s, kGapMinPeriods * median_period_s_);
      if (gap) note_gap(row);
    }
    have_t_ = true;
    last_t_s_ = row.sample.t_s;
  }
  const bool usable = row.sample_finite && row.t_finite && !gap;
  for (int imu = 0; imu < 2; ++imu) {
    const ImuSample& s = imu == 0 ? row.sample.upper : row.sample.fore;
    add_agreement(imu, s.gyr_rad_s, s.acc_m_s2, dt, usable);
  }
  if (!row.sample_finite) return gap;
  for (int imu = 0; imu < 2; ++imu) {  // before the full-scale test: deg/s rates pass 69.8 "rad/s"
    std::vector<uint32_t>& h = gyro_histogram_[static_cast<std::size_t>(imu)];
    if (h.empty()) h.assign(kGyroBins, 0);
    const double w = (imu == 0 ? row.sample.upper : row.sample.fore).gyr_rad_s.norm();
    const double bin = std::isfinite(w) ? std::min(w / kGyroBin_rad_s, static_cast<double>(kGyroBins - 1))
                                        : static_cast<double>(kGyroBins - 1);
    ++h[static_cast<std::size_t>(bin)];
  }
  if (const char* field = beyond_full_scale(row.sample)) {
    ++beyond_rows_;
    if (first_beyond_line_ == 0) {
      first_beyond_line_ = row.line;
      first_beyond_field_ = field;
    }
    row.sample_finite = false;  // a bad sample: never ticked, never NaN
    row.sample.upper = ImuSample{};
    row.sample.fore = ImuSample{};
    return gap;
  }
  for (int imu = 0; imu < 2; ++imu) {
    std::vector<uint32_t>& h = acc_histogram_[static_cast<std::size_t>(imu)];
    if (h.empty()) h.assign(kAccBins, 0);
    const double norm = (imu == 0 ? row.sample.upper : row.sample.fore).acc_m_s2.norm();
    const auto bin = static_cast<std::size_t>(std::min(norm / kAccBin_m_s2, static_cast<double>(kAccBins - 1)));
    ++h[bin];
  }
  return gap;
}

void InputChecks::add_agreement(int imu, const Vec3& gyr, const Vec3& acc, double dt, bool usable) {
  for (int scale = 0; scale < kScales; ++scale) add_agreement_at(scale, imu, gyr, acc, dt, usable);
}

void InputChecks::add_agreement_at(int scale, int imu, const Vec3& gyr, const Vec3& acc, double dt, bool usable) {
  Block& b = block_[index(scale, imu)];
  const double norm = acc.norm();
  const bool ok = usable && gyr.allFinite() && gyr.cwiseAbs().maxCoeff() < kAgreementMaxValue &&
                  norm > 0.0 && norm < kAgreementMaxValue && dt > 0.0;
  if (!ok) {
    b.active = false;  // the block is dropped: no agreement across a bad sample or a gap
    if (usable && norm > 0.0 && norm < kAgreementMaxValue) {
      b = Block{};
      b.active = true;
      b.start_dir = b.last_dir = acc / norm;
      const double reference = acc_reference_m_s2_[static_cast<std::size_t>(imu)];
      b.start_quiet = b.quiet = reference <= 0.0 || std::abs(norm / reference - 1.0) < kQuietAccFraction;
    }
    return;
  }
  const Vec3 dir = acc / norm;
  const double reference = acc_reference_m_s2_[static_cast<std::size_t>(imu)];
  const bool quiet = reference <= 0.0 || std::abs(norm / reference - 1.0) < kQuietAccFraction;
  if (!b.active) {
    b = Block{};
    b.active = true;
    b.start_dir = b.last_dir = dir;
    b.start_quiet = b.quiet = quiet;
    return;
  }
  b.quiet = quiet;
  for (int h = 0; h < GravityAgreement::kHypotheses; ++h) {
    // A world-fixed direction seen from the sensor turns by -w x g (true g = the hypothesis' flip).
    b.predicted[static_cast<std::size_t>(h)] -= gyr.cross(flipped(b.last_dir, h)) * dt;
  }
  b.last_dir = dir;
  b.duration_s += dt;
  if (b.duration_s >= kBlock_s[scale]) close_block(scale, imu);
}

void InputChecks::close_block(int scale, int imu) {
  Block& b = block_[index(scale, imu)];
  GravityAgreement& a = agreement_[index(scale, imu)];
  const Vec3 measured = b.last_dir - b.start_dir;
  const bool ends_quiet = b.start_quiet && b.quiet;
  // Chosen by the gyro's prediction alone: choosing by the measured change would favour noisy blocks.
  if (ends_quiet && b.predicted[0].norm() > kBlockMinTilt_rad) {
    ++a.blocks;
    a.measured2 += measured.squaredNorm();
    for (int h = 0; h < GravityAgreement::kHypotheses; ++h) {
      const auto k = static_cast<std::size_t>(h);
      a.dot[k] += b.predicted[k].dot(flipped(measured, h));
      a.predicted2[k] += b.predicted[k].squaredNorm();
    }
  }
  const Vec3 dir = b.last_dir;
  const bool quiet = b.quiet;
  b = Block{};
  b.active = true;
  b.start_dir = b.last_dir = dir;
  b.start_quiet = b.quiet = quiet;
}

double InputChecks::acc_median_m_s2(int imu) const {
  const std::vector<uint32_t>& h = acc_histogram_[static_cast<std::size_t>(imu)];
  uint64_t total = 0;
  for (const uint32_t n : h) total += n;
  if (total == 0) return std::numeric_limits<double>::quiet_NaN();
  uint64_t seen = 0;
  for (std::size_t i = 0; i < h.size(); ++i) {
    seen += h[i];
    if (2 * seen >= total) return (static_cast<double>(i) + 0.5) * kAccBin_m_s2;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

void InputChecks::check_acc_scale(int imu) {
  const double m = acc_median_m_s2(imu);
  if (!std::isfinite(m) || std::abs(m / kStandardGravity_m_s2 - 1.0) <= kAccScaleTolerance) return;
  warn("acc_scale", imu_name(imu) + " |acc| has a median of " + num("%.2f", m) + " m/s^2 over the run, not about "
                    "9.81 (1 g): the accelerometer unit or full-scale setting looks wrong (--acc-unit m/s2|g is " +
                    to_string(units_.acc) + "); the still detection and the zero pose rely on |acc| = g");
}

// The gyros' rates: in rad/s a limb's 99th percentile stays far below 35 rad/s (2000 deg/s, the
// common full scale); deg/s read as rad/s puts ordinary motion there.
std::string InputChecks::check_gyro_rates(int imu, const std::string& name) {
  const double p99 = gyro_p99_rad_s(imu);
  if (units_.gyro != GyroUnit::rad_s || !(p99 > kGyroP99DegPerSecond)) return {};
  const std::string text = imu_name(imu) + ": 1 % of the gyro rates exceed " + num("%.0f", p99) +
                           " rad/s (a limb rarely turns at 35 rad/s, 2000 deg/s): the gyros look like deg/s, "
                           "not rad/s; give --gyro-unit deg/s";
  if (!units_.gyro_given) return name + ": " + text + " (or --gyro-unit rad/s if they are rad/s)";
  warn("gyro_unit", text);
  return {};
}

double InputChecks::gyro_p99_rad_s(int imu) const {
  const std::vector<uint32_t>& h = gyro_histogram_[static_cast<std::size_t>(imu)];
  uint64_t total = 0;
  for (const uint32_t n : h) total += n;
  if (total < kMinGyroRows) return std::numeric_limits<double>::quiet_NaN();
  uint64_t seen = 0;
  for (std::size_t i = 0; i < h.size(); ++i) {
    seen += h[i];
    if (100 * seen >= 99 * total) return (static_cast<double>(i) + 1.0) * kGyroBin_rad_s;
  }
  return std::numeric_limits<double>::quiet_NaN();
}

std::string InputChecks::check_agreement(int imu, const std::string& name) {
  const std::string rates = check_gyro_rates(imu, name);
  if (!rates.empty()) return rates;
  for (const InputWarning& w : warnings_) {
    if (w.check == "gyro_unit" && w.message.rfind(imu_name(imu), 0) == 0) return {};  // said once
  }
  int scale = 0;  // the unit test on the block length with the most blocks
  for (int k = 1; k < kScales; ++k) {
    if (agreement_[index(k, imu)].blocks > agreement_[index(scale, imu)].blocks) scale = k;
  }
  const GravityAgreement& a = agreement_[index(scale, imu)];
  // Without agreement the accelerometer does not follow the gyro at all: the gain then says nothing.
  if (a.blocks < kMinBlocks || a.agreement(a.best()) < kUnitMinAgreement) return {};
  const int best = a.best();
  const double gain = a.gain(best);
  const std::string what = imu_name(imu) + ": the gyro turns the gravity direction " + num("%.1f", gain) +
                           " times as fast as the accelerometer sees it turn (over " + std::to_string(a.blocks) +
                           " motions of " + num("%g", kBlock_s[scale]) + " s)";
  if (units_.gyro == GyroUnit::rad_s && gain > kGainUnitMismatch) {
    const std::string text = what + ": the gyros look like deg/s, not rad/s; give --gyro-unit deg/s";
    if (!units_.gyro_given) return name + ": " + text + " (or --gyro-unit rad/s if they are rad/s)";
    warn("gyro_unit", text);
  }
  return {};
}

void InputChecks::check_flip(int imu) {
  for (int scale = 0; scale < kScales; ++scale) {
    const GravityAgreement& a = agreement_[index(scale, imu)];
    const int best = a.best();
    if (a.blocks < kMinBlocks || best == 0 || a.agreement(best) < kFlipMinAgreement ||
        a.agreement(best) - a.agreement(0) < kFlipMinMargin) {
      continue;
    }
    const std::string axis = acc_prefix(imu) + std::string(1, static_cast<char>('x' + best - 1));
    warn("acc_sign", imu_name(imu) + ": the gravity direction the accelerometer measures turns against the gyro's "
                     "rotation (agreement " + num("%.2f", a.agreement(0)) + " of 1; with " + axis + " negated " +
                     num("%.2f", a.agreement(best)) + "): " + axis + " looks sign-flipped (or the other two gyro "
                     "axes are). Check the axis signs of " + imu_name(imu) + "; the pronation sign and the zero "
                     "pose depend on them");
    return;
  }
}

std::string InputChecks::finish(const ImuOrderInput& order, const std::string& name) {
  for (int imu = 0; imu < 2; ++imu) {
    const std::string error = check_agreement(imu, name);
    if (!error.empty()) return error;
  }
  for (int imu = 0; imu < 2; ++imu) {
    check_flip(imu);
    check_acc_scale(imu);
  }
  if (beyond_rows_) {
    warn("full_scale", std::to_string(beyond_rows_) + " rows beyond any sensor's full scale (|gyro| > 4000 deg/s "
                       "or |acc| > 32 g), the first at line " + std::to_string(first_beyond_line_) + " (" +
                       first_beyond_field_ + "): treated as bad samples, not as motion. Check the sensor's "
                       "scale and the units (--gyro-unit, --acc-unit)");
  }
  if (gap_count_) {
    std::string text = std::to_string(gap_count_) + (gap_count_ == 1 ? " gap" : " gaps") + " in time (over " +
                       num("%g", std::max(kGapMin_s, kGapMinPeriods * median_period_s_)) + " s):";
    for (std::size_t i = 0; i < gaps_.size() && i < 3; ++i) {
      text += " line ";
      text += std::to_string(gaps_[i].line);
      text += " (t ";
      text += num("%.3f", gaps_[i].t_before_s);
      text += " -> ";
      text += num("%.3f", gaps_[i].t_after_s);
      text += " s)";
      text += i + 1 < std::min<std::size_t>(gaps_.size(), 3) ? "," : "";
    }
    if (gap_count_ > 3) text += ", ...";
    if (device_log_) {
      text += ". An elbowd raw log: the device's tracker went on across each (the stream stalled), and so "
              "does the replay, to give the device's output";
    } else {
      text += ". The tracker started afresh after each (filters, window and zero pose: it needs a new still "
              "pose); the summary's zero pose, onset and convergence are those after the last gap";
    }
    warn("gap", text);
  }
  order_ = imu_order(order);
  if (order_.tested && std::string(order_.verdict) == "swapped") {
    warn("imu_order", std::string("IMU1 and IMU2 look swapped (order score ") + num("%.2f", order_.score) + " of -1..1): the "
                      "axis found in IMU1 was vertical at the zero pose, like the forearm's long axis, and the one "
                      "in IMU2 horizontal, like the flexion axis; flexion and pronation are then exchanged. Check "
                      "which sensor is on the upper arm (IMU1: gyr1/acc1) and swap the columns");
  }
  return {};
}

std::string InputChecks::json() const {
  // Appended piecewise: GCC 12 -O3 reports a false -Wrestrict on "x" + std::string + "y".
  std::string j = "{\"units\":{\"gyro\":\"";
  j += to_string(units_.gyro);
  j += "\",\"acc\":\"";
  j += to_string(units_.acc);
  j += "\",\"time\":\"";
  j += to_string(units_.time);
  j += "\"},\"gap_count\":";
  j += std::to_string(gap_count_);
  j += ",\"gaps\":[";
  for (std::size_t i = 0; i < gaps_.size(); ++i) {
    if (i) j += ',';
    j += "{\"line\":";
    j += std::to_string(gaps_[i].line);
    j += ",\"t_before_s\":";
    j += shortest_or_null(gaps_[i].t_before_s);
    j += ",\"t_after_s\":";
    j += shortest_or_null(gaps_[i].t_after_s);
    j += '}';
  }
  j += "],\"beyond_full_scale_rows\":";
  j += std::to_string(beyond_rows_);
  j += ",\"first_beyond_full_scale_line\":";
  j += beyond_rows_ ? std::to_string(first_beyond_line_) : std::string("null");
  j += ",\"gravity_agreement\":[";
  for (int imu = 0; imu < 2; ++imu) {
    const GravityAgreement& a = agreement_[index(0, imu)];
    const GravityAgreement& l = agreement_[index(1, imu)];
    if (imu) j += ',';
    j += "{\"blocks\":";
    j += std::to_string(a.blocks);
    j += ",\"agreement\":";
    j += shortest_or_null(a.agreement(0));
    j += ",\"gain\":";
    j += shortest_or_null(a.gain(a.best()));
    j += ",\"best\":\"";
    j += kHypothesisNames[a.best()];
    j += "\",\"best_agreement\":";
    j += shortest_or_null(a.agreement(a.best()));
    j += ",\"long_blocks\":";
    j += std::to_string(l.blocks);
    j += ",\"long_agreement\":";
    j += shortest_or_null(l.agreement(0));
    j += ",\"long_best\":\"";
    j += kHypothesisNames[l.best()];
    j += "\",\"long_best_agreement\":";
    j += shortest_or_null(l.agreement(l.best()));
    j += ",\"acc_median_m_s2\":";
    j += shortest_or_null(acc_median_m_s2(imu));
    j += ",\"gyro_p99_rad_s\":";
    j += shortest_or_null(gyro_p99_rad_s(imu));
    j += '}';
  }
  j += "],\"imu_order\":{\"tested\":";
  j += order_.tested ? "true" : "false";
  j += ",\"score\":";
  j += order_.tested ? shortest_or_null(order_.score) : std::string("null");
  j += ",\"verdict\":\"";
  j += order_.verdict;
  j += "\"}}";
  return j;
}

}  // namespace elbowcal::recording
