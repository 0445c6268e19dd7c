// Zero-pose detector: finds a period in which both arm segments are still and returns the averaged
// R(1<-2) over it (the zero pose of the elbow angles) together with each IMU's mean accelerometer
// direction (the tracker signs the pronation axis with the forearm's). See docs/angles.md.
//
// Per tick: update() with both IMUs' gyro [rad/s] and accel [m/s^2] and the current R(1<-2).
// Stillness is judged from the variation of the signals, not from the gyro's magnitude, so that a
// constant gyro bias (up to gyro_bias_allowance_rad_s per axis) is still "still". For BOTH IMUs:
//   - the gyro averaged over the last gyro_average_time_s stays within gyro_still_threshold_rad_s of
//     the still window's mean gyro (the bias candidate), and that mean is within the bias allowance
//     plus the threshold on every axis;
//   - no single gyro sample is more than gyro_spike_threshold_rad_s from the bias candidate;
//   - | |acc| - g | <= acc_norm_tolerance_m_s2 and |acc - mean acc of the window| <= acc_deviation;
//   - the averaged accelerometer's direction stays within acc_tilt_threshold_rad of its direction at
//     the start of the run: a slow steady rotation that the gyro test would take for a bias tilts
//     the accelerometer (only a turn about the vertical does not, and it leaves R(1<-2) alone when
//     both segments turn together);
// and R(1<-2) is within rotation_deviation_threshold_rad of the window's mean. (The short gyro
// average matters on real arms: physiological tremor makes a standing wearer's upper-arm gyro swing by
// several deg/s per sample around its mean.) The window holds the most recent still samples of the
// current still run (at most hold_samples). When the run reaches hold_samples the zero pose is
// captured (first time, or after request_rezero()); while the same run goes on it is refined to the
// mean of the latest hold_samples (optional), so a filter that is still settling at the start does not
// bias the zero. Once the run ends the zero is fixed until the next request_rezero().
//
// Joint mode (joint_only): only the joint must be still, the arm may move as a whole (a wearer who
// turns, a robot arm moving its base). A sample is still when the relative rate
// w_r = -w1 + R(1<-2) w2, averaged over gyro_average_time_s, stays within gyro_still_threshold_rad_s
// of the window's mean (a constant bias difference is still: up to 1 + sqrt(3) allowances per axis,
// since R b2 can turn all of b2 onto one axis), no single w_r is a spike, and R(1<-2) is within
// rotation_deviation_threshold_rad of the window's mean and
// within acc_tilt_threshold_rad of the run's first gyro_average_time_s (the joint's slow drift). The
// accelerometer checks are skipped; its zero carries no gyro bias (gyro_bias_valid false).
// R(1<-2) comes from orientation filters that integrate the biased gyros: with the joint still it
// drifts at w_r's constant part b_r = -b1 + R b2, which the two R(1<-2) checks take for a slow joint
// motion (2 deg/s of bias difference drifts 0.5 deg in 0.25 s: OpenAXES circle-150 with 1.5-2.5
// deg/s per axis lost its joint zero so). To the gyros and R(1<-2) alone such a drift and a steady
// slow joint motion look the same; a bias estimate from a stretch where the accelerometers confirm
// that both segments were still tells them apart: set_gyro_bias_estimate() (the tracker passes the
// segments' detector's gyro_bias_candidate(), also from a rest shorter than the hold). With one, a
// sample that fails an R(1<-2) check is still if, for each failed check,
//   - R(1<-2)'s drift from the reference is within the check's limit of what the bias explains: the
//     filters' accelerometer (and magnetometer) corrections pull back between none and all of its
//     tilt part and of its part about the upper arm's up direction, so any share of each counts;
//     the bias's drift is b_r times the time since the window's mean, and since the run's first
//     gyro_average_time_s b_r integrated in the earth frame (each filter's error stays put there
//     while its segment turns): M b_r with M' = I - [w1]x M from the run's start;
//   - and, against the run's first gyro_average_time_s, the joint's turn as the gyros see it less
//     the bias, the integral of w_r minus the bias's drift, is within acc_tilt_threshold_rad: a
//     joint that really moves, even against the bias's direction, still fails.
// The estimate only ever keeps a sample still that failed without it. Without one (and in segment
// mode) the checks are as above.
//
// capture_now() takes the zero pose at once from what is still (the current window) or, when nothing
// is, from the single current sample: an explicit zero-pose time for recordings made without a rest.
//
// Fixed-size state (kMaxHoldSamples ring), no heap, no exceptions; O(1) per tick, plus
// O(gyro_average_samples <= 64) on the ticks that write the zero (its newest samples left out).
#pragma once

#include <array>
#include <cstdint>

#include "elbowcal/types.hpp"

namespace elbowcal {

/// Ring capacity: the longest hold window [samples] (5.12 s at 100 Hz).
constexpr uint32_t kZeroPoseMaxHoldSamples = 512;
/// Ring capacity of the gyro average [samples] (0.64 s at 100 Hz).
constexpr uint32_t kZeroPoseMaxGyroAverageSamples = 64;

struct ZeroPoseParams {
  double sample_rate_hz = 100.0;  ///< tick rate [Hz], default 100
  /// Still time needed for a zero pose [s], default 0.5: the shortest rest a wearer is asked for
  /// (real rigs start with 0.7-1.2 s); the average of 50 samples at 100 Hz is far below the
  /// filters' own tilt error.
  double hold_time_s = 0.5;
  /// Limit on |mean gyr over gyro_average_time_s - the window's mean gyr|, each IMU [rad/s],
  /// default 2 deg/s: above the 0.25 s mean of a standing wearer's tremor (at most 1.3 deg/s on the
  /// shared real arm recording) and averaged noise, below a deliberate motion's change of rate.
  double gyro_still_threshold_rad_s = 2.0 * kRadPerDeg;
  /// A constant gyro reading up to this per axis [rad/s] counts as bias, not motion; default
  /// 5 deg/s (an uncalibrated MEMS gyro's zero-rate level; LSM6DSO: +-1 deg/s typical).
  double gyro_bias_allowance_rad_s = 5.0 * kRadPerDeg;
  /// Limit on the angle between the accelerometer averaged over gyro_average_time_s and its
  /// average over the run's first gyro_average_time_s, each IMU [rad], default 0.5 deg: a steady
  /// tilting rotation of 2 deg/s or more (0.5 deg per 0.25 s) cannot fill a 0.5 s hold; the noise of
  /// a 0.25 s mean of 0.03 m/s^2 accelerometer noise is 0.035 deg per axis.
  double acc_tilt_threshold_rad = 0.5 * kRadPerDeg;
  /// Length of the gyro average [s], default 0.25 (clamped to [1, 64] samples).
  double gyro_average_time_s = 0.25;
  /// Limit on any single |gyr - the window's mean gyr| sample, each IMU [rad/s], default 20 deg/s:
  /// ends a run at the first sample of a real motion (tremor on the real recording peaks near
  /// 11 deg/s).
  double gyro_spike_threshold_rad_s = 20.0 * kRadPerDeg;
  /// Per-sample |acc - window mean acc| limit for each IMU [m/s^2], default 0.5: 12 sigma of
  /// 0.03 m/s^2 per-axis noise (6 sigma at twice that), a 2.9 deg tilt; slower relative drifts are
  /// caught by rotation_deviation_threshold_rad.
  double acc_deviation_threshold_m_s2 = 0.5;
  /// Per-sample | |acc| - kGravity_m_s2 | limit for each IMU [m/s^2], default 2.0 (rejects
  /// shocks and free fall, leaves room for an uncalibrated accelerometer scale).
  double acc_norm_tolerance_m_s2 = 2.0;
  /// Per-sample angle between R(1<-2) and the window's mean [rad], default 2 deg: catches a relative
  /// orientation that drifts while the gyros read still (orientation filters still converging).
  double rotation_deviation_threshold_rad = 2.0 * kRadPerDeg;
  /// Capture a zero pose by itself at the first still run of hold_time_s (and after
  /// request_rezero()). Default true; false leaves the zero to request_capture() alone.
  bool automatic_capture = true;
  /// NaN/Inf samples are skipped (not counted, not averaged); more than this many in a row
  /// [samples] restart the still run, since the arm may have moved meanwhile. Default 10 (0.1 s).
  uint32_t max_consecutive_bad_samples = 10;
  /// Keep refining the zero to the latest hold window while the capturing still run lasts.
  /// Default true.
  bool refine_while_still = true;
  /// Judge the stillness of the joint alone (see the file comment); default false (both segments).
  bool joint_only = false;
};

/// Derived from ZeroPoseParams once, in the constructor.
struct ZeroPoseCoefficients {
  uint32_t hold_samples = 100;            ///< round(hold_time_s * rate), in [1, kMax] [samples]
  uint32_t gyro_average_samples = 25;     ///< round(gyro_average_time_s * rate), in [1, kMax] [samples]
  double gyro_threshold_sq = 0.0;         ///< gyro_still_threshold^2 [(rad/s)^2]
  double gyro_bias_limit_rad_s = 0.0;     ///< allowance (joint mode: 1 + sqrt(3) of them) + still threshold, per axis [rad/s]
  double acc_tilt_min_cos = 0.0;          ///< cos(acc_tilt_threshold) [1]
  double gyro_spike_threshold_sq = 0.0;   ///< gyro_spike_threshold^2 [(rad/s)^2]
  double acc_deviation_threshold_sq = 0.0;  ///< [(m/s^2)^2]
  double acc_norm_min_sq = 0.0;           ///< (g - tolerance)^2, 0 if tolerance >= g [(m/s^2)^2]
  double acc_norm_max_sq = 0.0;           ///< (g + tolerance)^2 [(m/s^2)^2]
  double rotation_min_abs_dot = 0.0;      ///< cos(rotation_deviation_threshold/2): |q . mean| bound [1]
  double rotation_drift_min_abs_dot = 0.0;  ///< joint mode: cos(acc_tilt_threshold/2), |q . run start| bound [1]
  double sample_period_s = 0.01;          ///< 1 / sample_rate_hz: the time per sample of the drift [s]
  double rotation_drift_limit_sq = 0.0;   ///< joint mode with a bias estimate: acc_tilt_threshold^2 [rad^2]
  double rotation_max_chord_sq = 0.0;     ///< (2 sin(rotation_deviation_threshold/2))^2 [rad^2]
  double rotation_drift_max_chord_sq = 0.0;  ///< (2 sin(acc_tilt_threshold/2))^2 [rad^2]
};

/// Why a sample did or did not count as still (first failing check, upper arm checked first).
enum class StillCheck : uint8_t {
  still = 0,
  bad_sample,                  ///< NaN/Inf input or a zero quaternion: skipped
  upper_rotating,              ///< IMU1 gyro changing, beyond the bias allowance or a spike
  fore_rotating,               ///< IMU2 gyro changing, beyond the bias allowance or a spike
  upper_acc_norm,              ///< IMU1 |acc| far from g
  fore_acc_norm,               ///< IMU2 |acc| far from g
  upper_acc_changing,          ///< IMU1 acc moved away from the window mean or tilted (restarts the run)
  fore_acc_changing,           ///< IMU2 acc moved away from the window mean or tilted (restarts the run)
  relative_rotation_changing,  ///< R(1<-2) moved away from the window mean (restarts the run)
  joint_rotating,              ///< joint mode: the relative rate changing, beyond the allowance or a spike
};
const char* to_string(StillCheck c);

enum class ZeroPoseEvent : uint8_t {
  none = 0,
  captured,  ///< a new zero pose (first one, after request_rezero(), or by capture_now())
  refined,   ///< the zero pose was updated by the still run that captured it
};
const char* to_string(ZeroPoseEvent e);

/// The zero pose: averages over the still window.
struct ZeroPose {
  Quat q_upper_from_fore = Quat::Identity();   ///< mean R(1<-2) as a unit quaternion, w >= 0
  Mat3 r_upper_from_fore = Mat3::Identity();   ///< the same as a rotation matrix
  Vec3 acc_dir_upper = Vec3::UnitZ();  ///< unit mean accel in IMU1 frame: points UP (against gravity)
  Vec3 acc_dir_fore = Vec3::UnitZ();   ///< unit mean accel in IMU2 frame: points UP (against gravity)
  double acc_norm_upper_m_s2 = 0.0;    ///< |mean accel| IMU1 [m/s^2]
  double acc_norm_fore_m_s2 = 0.0;     ///< |mean accel| IMU2 [m/s^2]
  double rotation_spread_rad = 0.0;    ///< RMS angle of the window's R(1<-2) about the mean [rad]
  /// Mean gyr over the still run but its newest gyro_average_time_s (a motion's smooth start can
  /// pass the still test for a moment), or over the window while the run is shorter: each IMU's
  /// gyro bias [rad/s].
  Vec3 gyro_bias_upper_rad_s = Vec3::Zero();
  Vec3 gyro_bias_fore_rad_s = Vec3::Zero();
  /// The two biases above are the segments' (false in joint mode: the segments moved; they are 0).
  bool gyro_bias_valid = true;
  /// Samples averaged: the window, less its newest gyro_average_time_s once it holds twice that
  /// (a motion's slow start can pass the still test for a moment).
  uint32_t samples = 0;
  uint64_t last_sample_index = 0;      ///< index (count of update() calls, from 0) of the newest one
};

/// Result of one update().
struct ZeroPoseStatus {
  StillCheck check = StillCheck::bad_sample;  ///< this sample's classification
  ZeroPoseEvent event = ZeroPoseEvent::none;  ///< what happened to the zero pose on this sample
  uint32_t window_samples = 0;  ///< still samples in the current window (<= hold_samples)
  uint32_t run_samples = 0;     ///< still samples in the current run (saturates at 2^32-1)
  bool has_zero = false;        ///< a zero pose is available (it may be an old one, see below)
  bool rezero_pending = false;  ///< request_rezero() was called and no new zero captured yet
};

/// All mutable state; fixed size.
struct ZeroPoseState {
  struct StillSample {
    Eigen::Vector4d q_wxyz = Eigen::Vector4d(1.0, 0.0, 0.0, 0.0);  ///< sign-aligned R(1<-2)
    Vec3 acc_upper_m_s2 = Vec3::Zero();
    Vec3 acc_fore_m_s2 = Vec3::Zero();
    Vec3 gyr_upper_rad_s = Vec3::Zero();
    Vec3 gyr_fore_rad_s = Vec3::Zero();
  };
  struct GyroSample {
    Vec3 upper_rad_s = Vec3::Zero();
    Vec3 fore_rad_s = Vec3::Zero();
    Vec3 acc_upper_m_s2 = Vec3::Zero();
    Vec3 acc_fore_m_s2 = Vec3::Zero();
  };
  /// Ring of the latest good samples' gyro and accel (the short averages).
  std::array<GyroSample, kZeroPoseMaxGyroAverageSamples> gyro{};
  uint32_t gyro_head = 0;      ///< index of the oldest gyro sample
  uint32_t gyro_count = 0;     ///< gyro samples in the ring (never reset by a run restart)
  Vec3 gyro_upper_sum_rad_s = Vec3::Zero();  ///< sum of the gyro ring, IMU1
  Vec3 gyro_fore_sum_rad_s = Vec3::Zero();   ///< sum of the gyro ring, IMU2
  Vec3 short_acc_upper_sum_m_s2 = Vec3::Zero();  ///< sum of the ring's IMU1 accel
  Vec3 short_acc_fore_sum_m_s2 = Vec3::Zero();   ///< sum of the ring's IMU2 accel
  std::array<StillSample, kZeroPoseMaxHoldSamples> window{};  ///< ring of the run's latest samples
  uint32_t window_head = 0;    ///< index of the oldest sample in the ring
  uint32_t window_count = 0;   ///< samples in the ring
  Eigen::Vector4d q_sum = Eigen::Vector4d::Zero();  ///< sum of the ring's aligned quaternions
  Vec3 acc_upper_sum_m_s2 = Vec3::Zero();           ///< sum of the ring's IMU1 accel
  Vec3 acc_fore_sum_m_s2 = Vec3::Zero();            ///< sum of the ring's IMU2 accel
  Vec3 gyr_upper_sum_rad_s = Vec3::Zero();          ///< sum of the ring's IMU1 gyro
  Vec3 gyr_fore_sum_rad_s = Vec3::Zero();           ///< sum of the ring's IMU2 gyro
  Vec3 run_gyr_upper_sum_rad_s = Vec3::Zero();      ///< sum of the whole run's IMU1 gyro
  Vec3 run_gyr_fore_sum_rad_s = Vec3::Zero();       ///< sum of the whole run's IMU2 gyro
  /// Sums of the accel over the run's first gyro_average_samples samples: its start direction.
  Vec3 run_start_acc_upper_sum_m_s2 = Vec3::Zero();
  Vec3 run_start_acc_fore_sum_m_s2 = Vec3::Zero();
  /// Joint mode: the aligned R(1<-2) summed over the run's first gyro_average_samples samples.
  Eigen::Vector4d run_start_q_sum = Eigen::Vector4d::Zero();
  /// Joint mode: the sum, over the run's first gyro_average_samples samples, of the run's w_r sum up
  /// to and with each (w_r's integral, over the sample period) [rad/s].
  Vec3 run_start_rate_integral_sum_rad_s = Vec3::Zero();
  /// Joint mode: M, the integral since the run's start of the transport of IMU1's frame
  /// (M' = I - [w1]x M), so that M b_r is a still joint's bias drift [s]; and its sum over the run's
  /// first gyro_average_samples samples [s].
  Mat3 run_drift_transport_s = Mat3::Zero();
  Mat3 run_start_drift_transport_sum_s = Mat3::Zero();
  /// Joint mode: each IMU's gyro bias from set_gyro_bias_estimate() [rad/s] (valid when the flag is).
  Vec3 bias_estimate_upper_rad_s = Vec3::Zero();
  Vec3 bias_estimate_fore_rad_s = Vec3::Zero();
  bool bias_estimate_valid = false;
  uint32_t run_samples = 0;             ///< still samples since the run began
  uint32_t consecutive_bad_samples = 0; ///< NaN/Inf samples in a row
  bool run_captured = false;    ///< the current run produced the current zero (refining allowed)
  bool has_zero = false;
  bool rezero_pending = false;
  bool capture_requested = false;  ///< request_capture() was called; the next update() captures
  uint64_t sample_index = 0;    ///< update() calls so far
  ZeroPose zero;
};

class ZeroPoseDetector {
 public:
  /// Invalid parameters (non-finite, non-positive) fall back to their defaults; hold_time_s is
  /// clamped to [1, kZeroPoseMaxHoldSamples] samples. coefficients() shows what is in effect.
  explicit ZeroPoseDetector(const ZeroPoseParams& params = {});

  /// One tick. q_upper_from_fore = R(1<-2) = q1^-1 q2 (need not be normalised; either sign).
  ZeroPoseStatus update(const Vec3& gyr_upper_rad_s, const Vec3& acc_upper_m_s2,
                        const Vec3& gyr_fore_rad_s, const Vec3& acc_fore_m_s2,
                        const Quat& q_upper_from_fore);
  /// Same, with R(1<-2) as a rotation matrix.
  ZeroPoseStatus update(const Vec3& gyr_upper_rad_s, const Vec3& acc_upper_m_s2,
                        const Vec3& gyr_fore_rad_s, const Vec3& acc_fore_m_s2,
                        const Mat3& r_upper_from_fore);
  /// Same, from a paired sample (magnetometer unused).
  ZeroPoseStatus update(const PairedSample& sample, const Quat& q_upper_from_fore);

  /// The next still period that starts after this call becomes the new zero. The old zero stays
  /// available (has_zero()) until then.
  void request_rezero();
  /// Take the zero pose at the next update(): the mean of the still window with that sample, or
  /// that sample alone when it is not still. Works whether a zero exists or not; the zero is
  /// refined while the run it starts goes on.
  void request_capture();
  /// Forget everything (no zero, no run, no bias estimate).
  void reset();
  /// Joint mode: each IMU's gyro bias [rad/s], estimated elsewhere (the segments' still run,
  /// gyro_bias_candidate()); the R(1<-2) checks then allow the drift it predicts (see the file
  /// comment). Kept until the next call or reset(); ignored in segment mode. Non-finite: ignored.
  void set_gyro_bias_estimate(const Vec3& upper_rad_s, const Vec3& fore_rad_s);
  /// Segment mode: true while the current still run holds at least gyro_average_samples samples, with
  /// each IMU's mean gyro over it [rad/s] (the run less its newest gyro_average_samples once it holds
  /// twice that, as ZeroPose::gyro_bias_*): the bias candidate its accelerometer checks back. False in
  /// joint mode and between runs (the outputs are then left alone).
  bool gyro_bias_candidate(Vec3& upper_rad_s, Vec3& fore_rad_s) const;

  bool has_zero() const { return state_.has_zero; }
  bool rezero_pending() const { return state_.rezero_pending; }
  /// Valid when has_zero().
  const ZeroPose& zero_pose() const { return state_.zero; }

  const ZeroPoseParams& params() const { return params_; }
  const ZeroPoseCoefficients& coefficients() const { return coeffs_; }
  const ZeroPoseState& state() const { return state_; }

 private:
  StillCheck classify(const Vec3& gyr_upper, const Vec3& acc_upper, const Vec3& gyr_fore,
                      const Vec3& acc_fore, const Eigen::Vector4d& q) const;
  StillCheck classify_joint(const Vec3& relative_rate, const Eigen::Vector4d& q) const;
  bool rotation_moved(const Eigen::Vector4d& q, const Vec3& relative_rate) const;
  bool gyro_changing(const Vec3& gyr, const Vec3& short_sum, const Vec3& window_sum) const;
  bool acc_tilted(const Vec3& short_sum, const Vec3& run_start_sum) const;
  void push_gyro(const Vec3& gyr_upper, const Vec3& gyr_fore, const Vec3& acc_upper, const Vec3& acc_fore);
  ZeroPoseEvent capture_or_refine();
  ZeroPoseEvent capture();
  void clear_gyro();
  void clear_run();
  void push_still(const Eigen::Vector4d& q, const Vec3& acc_upper, const Vec3& acc_fore,
                  const Vec3& gyr_upper, const Vec3& gyr_fore, const Vec3& upper_rate_rad_s);
  void write_zero();
  ZeroPoseStatus make_status(StillCheck check, ZeroPoseEvent event) const;

  ZeroPoseParams params_;
  ZeroPoseCoefficients coeffs_;
  ZeroPoseState state_;
};

}  // namespace elbowcal
