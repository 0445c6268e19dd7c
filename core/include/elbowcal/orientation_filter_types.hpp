// The orientation filter's parameters, derived coefficients and state (and the small fixed-size
// vector/quaternion helpers its arithmetic uses), split from the filter (orientation_filter.hpp) so
// that each file holds one job. Templated on the scalar T (double, float, Fixed<24>).
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>

#include "elbowcal/fixed_point.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal {

/// Tunable parameters. Units in the names; every default is the one used for docs/filter-accuracy.md.
struct OrientationFilterParams {
  /// Time constant of the inertial-frame accelerometer low-pass: the sum of both first-order stages,
  /// i.e. its DC group delay [s]. Larger: more tolerance to linear acceleration, more reliance on the
  /// gyro (and its bias estimate). Default 4.0.
  double tau_acc_s = 4.0;
  /// Time constant of the magnetometer heading correction [s]. Default 9.0.
  double tau_mag_s = 9.0;

  /// End the accelerometer start-up (the plain running mean) when a rest ends during it, instead of
  /// after tau_acc_s. Default true: carried into the motion, the mean passes the sensor's
  /// acceleration at 1/n (6D double speed: 1.8-3.5 deg of forearm tilt for 3 s after onset; see
  /// update_inertial, docs/accuracy.md).
  bool end_startup_at_rest_end = true;
  /// Estimate the gyro bias during motion from the inclination correction. Default true.
  bool motion_bias_estimation = true;
  /// Estimate the gyro bias at rest from the low-passed gyro. Default true.
  bool rest_bias_estimation = true;
  /// 9D: also use the heading correction as a measurement of the bias about the vertical (the one
  /// component the accelerometer never sees while the sensor turns about the vertical). Default
  /// false: it helps on synthetic data but costs ~0.015 deg of 9D total on BROAD (docs/filter-accuracy.md).
  bool heading_bias_estimation = false;
  /// Detect and reject magnetic disturbances. Default true.
  bool mag_disturbance_rejection = true;

  /// Initial standard deviation of the bias estimate [rad/s]; also the bound of its uncertainty.
  /// Default 0.5 deg/s.
  double bias_sigma_init_rad_s = 0.5 * kRadPerDeg;
  /// Time in which an unobserved bias's uncertainty grows by 0.1 deg/s (std) [s]. Default 100.
  double bias_forgetting_time_s = 100.0;
  /// Steady-state standard deviation of the bias estimate during sustained motion [rad/s]; sets the
  /// weight of the inclination correction as a bias measurement. Default 0.1 deg/s.
  double bias_sigma_motion_rad_s = 0.1 * kRadPerDeg;
  /// Steady-state standard deviation of the bias estimate during sustained rest [rad/s]; sets the
  /// weight of the low-passed gyro as a bias measurement. Default 0.03 deg/s.
  double bias_sigma_rest_rad_s = 0.03 * kRadPerDeg;
  /// Bias estimate is clipped to +- this per axis [rad/s]. Default 6 deg/s: above the 5 deg/s a
  /// still pose may carry (ZeroPoseParams::gyro_bias_allowance_rad_s, seed_gyro_bias()).
  double bias_max_rad_s = 6.0 * kRadPerDeg;

  /// Low-pass time constant of the rest detector's gyro and accelerometer signals [s]. Default 0.5.
  double rest_filter_tau_s = 0.5;
  /// Minimum duration of the rest condition before rest is declared [s]. Default 1.5.
  double rest_min_s = 1.5;
  /// Rest: |low-passed gyro - bias estimate| below this [rad/s]. Default 2 deg/s.
  double rest_gyr_th_rad_s = 2.0 * kRadPerDeg;
  /// Rest: |acc - low-passed acc| below this [m/s^2]. Default 0.5.
  double rest_acc_th_m_s2 = 0.5;

  /// Low-pass time constant of the measured field norm and dip [s]. Default 0.05.
  double mag_current_tau_s = 0.05;
  /// Time constant with which the reference norm/dip follow an undisturbed field [s]. Default 20.
  double mag_ref_tau_s = 20.0;
  /// Disturbed when |norm - ref| exceeds this fraction of the reference norm [1]. Default 0.1.
  double mag_norm_th = 0.1;
  /// Disturbed when the dip angle differs from the reference by more than this [deg]. Default 10.
  double mag_dip_th_deg = 10.0;
  /// A consistent new field seen this long during motion replaces the reference [s]. Default 20.
  double mag_new_time_s = 20.0;
  /// Same, before the first reference has been confirmed [s]. Default 5.
  double mag_new_first_time_s = 5.0;
  /// Only samples with |gyr - bias| above this count towards a new reference [rad/s]. Default 20 deg/s.
  double mag_new_min_gyr_rad_s = 20.0 * kRadPerDeg;
  /// The field must match the reference this long before it is used again [s]. Default 0.5.
  double mag_min_undisturbed_s = 0.5;
  /// After this long of rejection the field is used anyway, with a reduced gain [s]. Default 60.
  double mag_max_rejection_s = 60.0;
  /// Gain divisor for such forced use, and the rate at which the rejection time recovers [1]. Default 2.
  double mag_rejection_factor = 2.0;
};

namespace filter_detail {

template <class T>
struct V3 {
  T x{}, y{}, z{};
};

template <class T>
struct Q4 {
  T w{}, x{}, y{}, z{};
};

template <class T>
inline T dot(const V3<T>& a, const V3<T>& b) {
  return a.x * b.x + a.y * b.y + a.z * b.z;
}

template <class T>
inline Q4<T> mul(const Q4<T>& a, const Q4<T>& b) {
  return {a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z, a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
          a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x, a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w};
}

/// v' = q v q*, as v + w t + u x t with t = 2 u x v (15 multiplications).
template <class T>
inline V3<T> rotate(const Q4<T>& q, const V3<T>& v) {
  const T tx = (q.y * v.z - q.z * v.y) + (q.y * v.z - q.z * v.y);
  const T ty = (q.z * v.x - q.x * v.z) + (q.z * v.x - q.x * v.z);
  const T tz = (q.x * v.y - q.y * v.x) + (q.x * v.y - q.y * v.x);
  return {v.x + q.w * tx + (q.y * tz - q.z * ty), v.y + q.w * ty + (q.z * tx - q.x * tz),
          v.z + q.w * tz + (q.x * ty - q.y * tx)};
}

/// One Newton step towards unit norm, for quaternions already within ~1e-3 of unit length:
/// q *= (3 - |q|^2) / 2. The residual error is quadratic in the deviation; no sqrt, no division.
/// Farther from unit length (never in normal operation) it falls back to an exact normalisation.
template <class T>
inline void renormalize_near_unit(Q4<T>& q, T three, T half) {
  const T n2 = q.w * q.w + q.x * q.x + q.y * q.y + q.z * q.z;
  const T one = three - half - half - half - half;
  const T tol = half * half * half * half * half * half * half;  // 2^-7
  T f;
  if (n2 > one - tol && n2 < one + tol) {
    f = (three - n2) * half;
  } else if (n2 > T{}) {
    f = one / ScalarTraits<T>::sqrt(n2);
  } else {
    q = {one, T{}, T{}, T{}};
    return;
  }
  q = {q.w * f, q.x * f, q.y * f, q.z * f};
}

/// First-order low-pass step: state += k (input - state).
template <class T>
inline void lowpass(T& state, T input, T k) {
  state = state + k * (input - state);
}
template <class T>
inline void lowpass(V3<T>& state, const V3<T>& input, T k) {
  lowpass(state.x, input.x, k);
  lowpass(state.y, input.y, k);
  lowpass(state.z, input.z, k);
}

}  // namespace filter_detail

/// Gains and thresholds derived from the parameters and the sample period (constructor only).
template <class T>
struct OrientationFilterCoefficients {
  double sample_period_s = 0.01;  ///< [s]
  T half_period_s{};              ///< T/2 [s]
  T k_acc_stage{};                ///< per-stage gain of the inertial-frame accelerometer low-pass [1]
  uint32_t acc_init_samples = 0;  ///< samples of averaging start-up (tau_acc / T) [samples]
  T k_rest_lp{};                  ///< rest detector low-pass gain [1]
  T rest_gyr_th2{};               ///< squared gyro threshold [(rad/s)^2]
  T rest_acc_th2{};               ///< squared accelerometer threshold [g^2]
  uint32_t rest_min_samples = 0;  ///< [samples]
  uint32_t rest_lp_samples = 0;   ///< rest_filter_tau_s [samples]: the weight of the rest low-passes
  // The bias Kalman filter works in scaled units: bias * kBiasScale [rad/s], variances * kBiasScale^2.
  T bias_p_init{};                ///< initial and maximum variance, scaled [(rad/s)^2]
  T bias_p_growth{};              ///< variance added per sample, scaled [(rad/s)^2]
  T bias_r_motion{};              ///< measurement variance during motion, scaled, / meas_scale^2
  T bias_r_rest{};                ///< measurement variance at rest, scaled, / meas_scale^2
  /// 1 / meas_scale: measurement rows and values are divided by a power of two meas_scale so that
  /// the measurement variances fit the fixed-point range [1].
  T bias_meas_unscale{};
  T rest_meas_gain{};             ///< kBiasScale / meas_scale: gyro [rad/s] -> rest measurement [1]
  /// Cube root of 2 kBiasScale / T: applied three times, turns a correction quaternion component into
  /// a scaled rate [rad/s] while every intermediate stays within the fixed-point range [1/s^(1/3)].
  T rate_scale_cbrt{};
  T bias_max_scaled{};            ///< bias clip, scaled by kBiasScale [rad/s]
  T bias_step_max{};              ///< clip of the correction's half angle used for bias [rad]
  T k_mag{};                      ///< heading correction gain [1]
  uint32_t mag_init_samples = 0;  ///< samples of averaging start-up (tau_mag / T) [samples]
  T k_mag_current{};              ///< field norm/dip low-pass gain [1]
  T k_mag_ref{};                  ///< reference norm/dip low-pass gain [1]
  T mag_norm_th{};                ///< relative norm threshold [1]
  T mag_dip_th{};                 ///< threshold on the difference of sin(dip) [1]
  uint32_t mag_new_samples = 0;        ///< [samples]
  uint32_t mag_new_first_samples = 0;  ///< [samples]
  T mag_new_min_gyr2{};                ///< [(rad/s)^2]
  uint32_t mag_min_undisturbed_samples = 0;  ///< [samples]
  uint32_t mag_max_rejection_samples = 0;    ///< [samples]
  uint32_t mag_rejection_recovery = 1;       ///< rejection counter decrement per undisturbed sample
  uint32_t mag_bias_settle_samples = 0;      ///< steady heading correction needed before bias use (3 tau_mag)
  T mag_forced_gain_factor{};                ///< 1 / mag_rejection_factor [1]
};

/// Filter state. Bounded: quaternions unit, bias clipped, counters saturate.
template <class T>
struct OrientationFilterState {
  filter_detail::Q4<T> q_gyr;    ///< strapdown orientation, sensor -> almost-inertial frame I
  filter_detail::Q4<T> q_incl;   ///< inclination correction, I -> E' (rotation about a horizontal axis)
  T heading_w{}, heading_z{};    ///< heading correction, E' -> ENU: quaternion (w, 0, 0, z)
  filter_detail::V3<T> acc_lp1, acc_lp2;  ///< accelerometer in I, low-pass stages 1 and 2 [g]
  filter_detail::V3<T> rot_lp1[2], rot_lp2[2];  ///< rows 0, 1 of R(sensor -> E'), low-passed
  uint32_t acc_samples = 0;      ///< accelerometer samples since reset (saturating)
  uint32_t acc_mean_samples = 0; ///< samples (weight) in the start-up running mean of acc_lp1 (saturating)
  bool acc_startup_ended = false; ///< a rest ended during the start-up, which ended it (update_inertial)
  filter_detail::V3<T> bias_scaled;  ///< gyro bias times kBiasScale [rad/s]
  /// Bias covariance, scaled by kBiasScale^2, upper triangle: xx, xy, xz, yy, yz, zz [(rad/s)^2].
  T bias_p[6]{};
  T rb_lp1[2]{}, rb_lp2[2]{};    ///< rows 0, 1 of R(sensor -> E') times the bias, low-passed, scaled
  filter_detail::V3<T> rest_gyr_lp;  ///< low-passed gyro for rest detection [rad/s]
  filter_detail::V3<T> rest_acc_lp;  ///< low-passed accelerometer for rest detection [g]
  uint32_t rest_samples = 0;     ///< consecutive samples meeting the rest condition
  bool resting = false;
  /// Bias estimate and covariance checkpointed every rest_filter_tau_s while resting, [0] the older
  /// and [1] the newer; a rest's end rolls the bias back to [0] (update_inertial).
  filter_detail::V3<T> rest_snap_bias[2];
  T rest_snap_p[2][6]{};
  uint32_t rest_snap_age = 0;    ///< samples since checkpoint [1]
  // Magnetometer.
  double mag_scale = 0.0;        ///< power of two bringing the first field's norm into [0.5, 1)
  bool mag_seen = false;
  bool mag_ref_confirmed = false;
  bool mag_disturbed = false;
  T mag_norm_lp{}, mag_dip_lp{};    ///< current field norm [scaled unit] and sin(dip) [1]
  T mag_ref_norm{}, mag_ref_dip{};  ///< reference
  T mag_cand_norm{}, mag_cand_dip{};  ///< candidate for a new reference
  uint32_t mag_cand_samples = 0;
  uint32_t mag_undisturbed_samples = 0;
  uint32_t mag_reject_samples = 0;
  uint32_t mag_samples = 0;      ///< heading corrections applied since reset (saturating)
  filter_detail::V3<T> rot2_lp;  ///< row 2 of R(sensor -> E'), low-passed like the heading correction
  T rb2_lp{};                    ///< (row 2 of R) . bias, scaled, low-passed the same way
  uint32_t mag_clean_samples = 0;  ///< consecutive samples of steady, undisturbed heading correction
  filter_detail::V3<T> last_gyr;  ///< last gyro sample [rad/s] (motion test for a new field)
  uint64_t rejected_inputs = 0;  ///< non-finite samples ignored
};

}  // namespace elbowcal
