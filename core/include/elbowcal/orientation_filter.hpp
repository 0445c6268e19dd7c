// OrientationFilter<T>: 6D/9D IMU orientation filter with gyro-bias estimation, rest detection,
// acceleration-tolerant inclination correction and magnetic-disturbance rejection.
//
// The ideas follow VQF (Laidig & Seel, Information Fusion 2023), re-derived for a fixed-point friendly
// implementation (see docs/filter.md):
//   q = q_heading (x) q_incl (x) q_gyr                              (sensor -> ENU)
//   - q_gyr: pure strapdown integration of (gyr - bias), sensor -> "almost inertial" frame I;
//   - the accelerometer, rotated into I, is low-pass filtered there (two first-order stages);
//     because I does not rotate with the sensor, the low-pass removes linear acceleration without
//     lagging the orientation; q_incl rotates the filtered vector exactly onto +z each sample;
//   - the correction q_incl needs per sample is the drift of I, i.e. the gyro bias seen through the
//     (low-passed) rotation matrix: an integrator on it estimates the bias during motion;
//   - at rest the bias is the low-passed gyro;
//   - q_heading is a rotation about z from the magnetometer's horizontal direction, with the field's
//     norm and dip compared to a reference to reject disturbances.
// Every update is trig- and exp-free: the gyro increment is a polynomial in |w T/2|^2, corrections use
// half-angle identities, and all filter gains are precomputed from the sample period.
//
// The arithmetic is templated on the scalar T (double, float, Fixed<24>); the public API takes and
// returns doubles. No heap, no exceptions; non-finite inputs are ignored; the state never holds NaN.
#pragma once

#include <cmath>
#include <algorithm>
#include <cstdint>

#include "elbowcal/fixed_point.hpp"
#include "elbowcal/types.hpp"
#include "elbowcal/orientation_filter_types.hpp"

namespace elbowcal {

template <class T>
class OrientationFilter {
 public:
  using Scalar = T;
  /// Internal scale of the bias state: keeps its resolution in fixed point (exact power of two).
  static constexpr double kBiasScale = 256.0;

  OrientationFilter(const OrientationFilterParams& params, double sample_period_s) : params_(params) {
    sample_period_valid_ = std::isfinite(sample_period_s) && sample_period_s > 0.0 && sample_period_s < 1.0;
    const double ts = sample_period_valid_ ? sample_period_s : 0.01;
    auto gain = [ts](double tau_s) { return tau_s > 0.0 ? 1.0 - std::exp(-ts / tau_s) : 1.0; };
    auto samples = [ts](double t_s) {
      const double n = std::ceil(t_s / ts - 1e-9);
      return n <= 0.0 ? uint32_t{0} : (n > 4.0e9 ? uint32_t{4000000000u} : static_cast<uint32_t>(n));
    };
    auto c = [](double v) { return ScalarTraits<T>::from_double(v); };
    OrientationFilterCoefficients<T>& k = coeffs_;
    k.sample_period_s = ts;
    k.half_period_s = c(0.5 * ts);
    k.k_acc_stage = c(gain(0.5 * params.tau_acc_s));
    k.acc_init_samples = samples(params.tau_acc_s);
    k.k_rest_lp = c(gain(params.rest_filter_tau_s));
    k.rest_gyr_th2 = c(params.rest_gyr_th_rad_s * params.rest_gyr_th_rad_s);
    const double acc_th_g = params.rest_acc_th_m_s2 / kGravity_m_s2;
    k.rest_acc_th2 = c(acc_th_g * acc_th_g);
    k.rest_min_samples = samples(params.rest_min_s);
    k.rest_lp_samples = samples(params.rest_filter_tau_s);
    const double s2 = kBiasScale * kBiasScale;
    const double sigma_init = params.bias_sigma_init_rad_s;
    k.bias_p_init = c(sigma_init * sigma_init * s2);
    // Process noise: the variance grows by (0.1 deg/s)^2 per forgetting time.
    const double growth = params.bias_forgetting_time_s > 0.0
                              ? (0.1 * kRadPerDeg) * (0.1 * kRadPerDeg) * s2 * ts / params.bias_forgetting_time_s
                              : 0.0;
    k.bias_p_growth = c(growth);
    // A scalar random walk (growth v per step) measured with noise r settles at P ~ sqrt(v r). Choose r
    // so that it settles at the requested steady-state variance p: r = p^2 / v + p.
    auto meas_var = [growth, s2](double sigma) {
      const double p = sigma * sigma * s2;
      return growth > 0.0 ? p * p / growth + p : p;
    };
    const double r_motion = meas_var(params.bias_sigma_motion_rad_s);
    const double r_rest = meas_var(params.bias_sigma_rest_rad_s);
    double meas_scale = 1.0;
    while ((std::max(r_motion, r_rest) / (meas_scale * meas_scale) > 16.0 || kBiasScale / meas_scale > 64.0) &&
           meas_scale < 65536.0) {
      meas_scale *= 2.0;
    }
    k.rest_meas_gain = c(kBiasScale / meas_scale);
    k.bias_r_motion = c(r_motion / (meas_scale * meas_scale));
    k.bias_r_rest = c(r_rest / (meas_scale * meas_scale));
    k.bias_meas_unscale = c(1.0 / meas_scale);
    k.rate_scale_cbrt = c(std::cbrt(2.0 * kBiasScale / ts));
    k.bias_max_scaled = c(params.bias_max_rad_s * kBiasScale);
    k.bias_step_max = c(2.0 * params.bias_max_rad_s * ts);  // on the quaternion component: half angle
    k.k_mag = c(gain(params.tau_mag_s));
    k.mag_init_samples = samples(params.tau_mag_s);
    k.k_mag_current = c(gain(params.mag_current_tau_s));
    k.k_mag_ref = c(gain(params.mag_ref_tau_s));
    k.mag_norm_th = c(params.mag_norm_th);
    k.mag_dip_th = c(std::sin(params.mag_dip_th_deg * kRadPerDeg));
    k.mag_new_samples = samples(params.mag_new_time_s);
    k.mag_new_first_samples = samples(params.mag_new_first_time_s);
    k.mag_new_min_gyr2 = c(params.mag_new_min_gyr_rad_s * params.mag_new_min_gyr_rad_s);
    k.mag_min_undisturbed_samples = samples(params.mag_min_undisturbed_s);
    k.mag_max_rejection_samples = samples(params.mag_max_rejection_s);
    const double factor = params.mag_rejection_factor >= 1.0 ? params.mag_rejection_factor : 1.0;
    k.mag_rejection_recovery = static_cast<uint32_t>(std::lround(factor < 1000.0 ? factor : 1000.0));
    k.mag_forced_gain_factor = c(1.0 / factor);
    k.mag_bias_settle_samples = samples(3.0 * params.tau_mag_s);
    reset();
  }

  /// 6D update: gyro [rad/s], accelerometer [m/s^2], both in the sensor frame.
  void update(const Vec3& gyr_rad_s, const Vec3& acc_m_s2) {
    if (!gyr_rad_s.allFinite() || !acc_m_s2.allFinite()) {
      ++state_.rejected_inputs;
      return;
    }
    update_inertial(gyr_rad_s, acc_m_s2);
  }

  /// 9D update: as 6D plus the magnetometer (any unit; only its direction, norm ratio and dip count).
  /// A non-finite or zero field makes this sample a 6D update.
  void update(const Vec3& gyr_rad_s, const Vec3& acc_m_s2, const Vec3& mag) {
    if (!gyr_rad_s.allFinite() || !acc_m_s2.allFinite()) {
      ++state_.rejected_inputs;
      return;
    }
    update_inertial(gyr_rad_s, acc_m_s2);
    if (!mag.allFinite()) {
      ++state_.rejected_inputs;
      return;
    }
    update_mag(mag);
  }

  /// Orientation, Hamilton quaternion sensor -> ENU (z up), unit norm.
  Quat orientation() const {
    using filter_detail::Q4;
    const Q4<T> qh{state_.heading_w, T{}, T{}, state_.heading_z};
    const Q4<T> q = filter_detail::mul(qh, filter_detail::mul(state_.q_incl, state_.q_gyr));
    Quat out(to_d(q.w), to_d(q.x), to_d(q.y), to_d(q.z));
    const double n = out.norm();
    if (!(n > 0.5) || !std::isfinite(n)) return Quat::Identity();  // unreachable; never NaN
    out.coeffs() /= n;
    return out;
  }
  /// Orientation without the heading correction (6D result): sensor -> E'.
  Quat orientation_6d() const {
    const auto q = filter_detail::mul(state_.q_incl, state_.q_gyr);
    Quat out(to_d(q.w), to_d(q.x), to_d(q.y), to_d(q.z));
    out.normalize();
    return out;
  }

  /// Current gyro bias estimate [rad/s], sensor frame (subtracted from the gyro before integration).
  Vec3 gyro_bias_rad_s() const {
    return Vec3(to_d(state_.bias_scaled.x), to_d(state_.bias_scaled.y), to_d(state_.bias_scaled.z)) /
           kBiasScale;
  }
  /// Replace the bias estimate by a measured one [rad/s] (the mean gyro over a still pose whose
  /// rest the detector could not see, the bias being beyond its threshold); clipped to
  /// bias_max_rad_s. Non-finite input is ignored. The covariance is kept.
  void seed_gyro_bias(const Vec3& bias_rad_s) {
    if (!bias_rad_s.allFinite()) return;
    state_.bias_scaled.x = clip(cst(bias_rad_s.x() * kBiasScale), coeffs_.bias_max_scaled);
    state_.bias_scaled.y = clip(cst(bias_rad_s.y() * kBiasScale), coeffs_.bias_max_scaled);
    state_.bias_scaled.z = clip(cst(bias_rad_s.z() * kBiasScale), coeffs_.bias_max_scaled);
  }
  /// True while the rest condition has held for at least rest_min_s.
  bool is_resting() const { return state_.resting; }
  /// True while the magnetic field differs from the reference and heading corrections are held.
  bool mag_disturbed() const { return state_.mag_disturbed; }
  /// Non-finite samples ignored since reset().
  uint64_t rejected_inputs() const { return state_.rejected_inputs; }
  /// False if the constructor got an unusable sample period (then 0.01 s is used).
  bool sample_period_valid() const { return sample_period_valid_; }

  /// Back to the initial state (identity orientation, zero bias, no field reference).
  void reset() {
    state_ = OrientationFilterState<T>{};
    const T one = c1();
    state_.q_gyr = {one, T{}, T{}, T{}};
    state_.q_incl = {one, T{}, T{}, T{}};
    state_.heading_w = one;
    state_.heading_z = T{};
    state_.bias_p[0] = coeffs_.bias_p_init;
    state_.bias_p[3] = coeffs_.bias_p_init;
    state_.bias_p[5] = coeffs_.bias_p_init;
  }

  const OrientationFilterParams& params() const { return params_; }
  const OrientationFilterCoefficients<T>& coefficients() const { return coeffs_; }
  const OrientationFilterState<T>& state() const { return state_; }

 private:
  using V = filter_detail::V3<T>;
  using Q = filter_detail::Q4<T>;

  static T cst(double v) { return ScalarTraits<T>::from_double(v); }
  static T c1() { return cst(1.0); }
  static double to_d(T v) { return ScalarTraits<T>::to_double(v); }
  static T tmin(T a, T b) { return b < a ? b : a; }
  static T tmax(T a, T b) { return a < b ? b : a; }
  static T clip(T v, T lim) { return tmin(tmax(v, -lim), lim); }
  static uint32_t inc(uint32_t n) { return n == UINT32_MAX ? n : n + 1; }

  void update_inertial(const Vec3& gyr_rad_s, const Vec3& acc_m_s2) {
    const V gyr{cst(gyr_rad_s.x()), cst(gyr_rad_s.y()), cst(gyr_rad_s.z())};
    // Accelerometer in units of g: +-16 g fits the fixed-point range with room for squares.
    constexpr double kGPerMs2 = 1.0 / kGravity_m_s2;
    const V acc{cst(acc_m_s2.x() * kGPerMs2), cst(acc_m_s2.y() * kGPerMs2), cst(acc_m_s2.z() * kGPerMs2)};
    V bias = unscaled_bias();
    const bool was_resting = detect_rest(gyr, acc, bias);
    integrate_gyro(gyr, bias);
    const bool acc_startup = lowpass_acc(acc, was_resting);
    Q corr{c1(), T{}, T{}, T{}};
    const bool have_corr = correct_inclination(corr);
    estimate_bias(corr, have_corr, acc_startup);
    state_.last_gyr = gyr;
  }

  /// The bias estimate [rad/s] (bias_scaled / kBiasScale).
  V unscaled_bias() const {
    const T bias_unscale = cst(1.0 / kBiasScale);
    const V& b = state_.bias_scaled;
    return {b.x * bias_unscale, b.y * bias_unscale, b.z * bias_unscale};
  }

  /// Rest detection (sensor frame): slow gyro and an accelerometer close to its own low-pass. Updates
  /// `resting` and the bias checkpoints; a rest's end rolls the bias back, and `bias` with it.
  /// Returns whether the previous sample was at rest.
  bool detect_rest(const V& gyr, const V& acc, V& bias) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    if (s.acc_samples == 0) {
      s.rest_gyr_lp = gyr;
      s.rest_acc_lp = acc;
    } else {
      lowpass(s.rest_gyr_lp, gyr, k.k_rest_lp);
      lowpass(s.rest_acc_lp, acc, k.k_rest_lp);
    }
    const V acc_dev{acc.x - s.rest_acc_lp.x, acc.y - s.rest_acc_lp.y, acc.z - s.rest_acc_lp.z};
    // Against the bias estimate, so that a bias seeded from a still pose (seed_gyro_bias) lets the
    // detector see rests however large the bias.
    const V gyr_dev{s.rest_gyr_lp.x - bias.x, s.rest_gyr_lp.y - bias.y, s.rest_gyr_lp.z - bias.z};
    if (dot(gyr_dev, gyr_dev) < k.rest_gyr_th2 && dot(acc_dev, acc_dev) < k.rest_acc_th2) {
      s.rest_samples = inc(s.rest_samples);
    } else {
      s.rest_samples = 0;
    }
    const bool was_resting = s.resting;
    s.resting = s.rest_samples >= k.rest_min_samples && k.rest_min_samples > 0;
    checkpoint_rest_bias(was_resting, bias);
    return was_resting;
  }

  /// The rest measurement is the low-passed gyro, which the detector also tests: by the sample at which
  /// it sees the motion (0.19 s after a smooth onset on 6D seed 46), the measurement has carried the
  /// onset into the bias for several samples (0.054 deg/s there). Checkpoint the bias, before this
  /// sample's update, every rest_filter_tau_s while resting; when the rest ends, go back to the older
  /// checkpoint (taken 1-2 rest_filter_tau_s ago, before the low-pass could see the new motion).
  void checkpoint_rest_bias(bool was_resting, V& bias) {
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    if (s.resting) {
      if (!was_resting || ++s.rest_snap_age >= k.rest_lp_samples) {
        s.rest_snap_bias[0] = was_resting ? s.rest_snap_bias[1] : s.bias_scaled;
        s.rest_snap_bias[1] = s.bias_scaled;
        for (int i = 0; i < 6; ++i) {
          s.rest_snap_p[0][i] = was_resting ? s.rest_snap_p[1][i] : s.bias_p[i];
          s.rest_snap_p[1][i] = s.bias_p[i];
        }
        s.rest_snap_age = 0;
      }
    } else if (was_resting) {
      s.bias_scaled = s.rest_snap_bias[0];
      for (int i = 0; i < 6; ++i) s.bias_p[i] = s.rest_snap_p[0][i];
      bias = unscaled_bias();
      // A rest that ends during the accelerometer start-up ends the start-up: its plain running
      // mean (each sample 1/n, one stage) was restarted at the rest's declaration and is the still
      // pose's vertical; carried into the motion it passes the sensor's acceleration at 1/n, i.e.
      // its velocity change over the mean's length (a forearm at double speed on a 3 s still pose:
      // 1.8-3.5 deg of tilt error for 3 s after onset, against 0.2-0.6 deg once the two-stage
      // low-pass runs). The two stages start from that mean. (acc_samples keeps counting: the
      // magnetometer's start-up follows acc_samples, not the accelerometer's start-up flag.)
      if (params_.end_startup_at_rest_end && s.acc_samples < k.acc_init_samples) s.acc_startup_ended = true;
    }
  }

  /// Strapdown: dq = (cos x, v sin(x)/x), x = |v|, v = (gyr - bias) T/2, as polynomials in x^2.
  void integrate_gyro(const V& gyr, const V& bias) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    const T one = c1();
    const V v{(gyr.x - bias.x) * k.half_period_s, (gyr.y - bias.y) * k.half_period_s,
              (gyr.z - bias.z) * k.half_period_s};
    const T x2 = dot(v, v);
    const T cos_x = one - x2 * cst(0.5) + x2 * x2 * cst(1.0 / 24.0) - x2 * x2 * x2 * cst(1.0 / 720.0);
    const T sinc_x = one - x2 * cst(1.0 / 6.0) + x2 * x2 * cst(1.0 / 120.0) - x2 * x2 * x2 * cst(1.0 / 5040.0);
    const Q dq{cos_x, v.x * sinc_x, v.y * sinc_x, v.z * sinc_x};
    s.q_gyr = mul(s.q_gyr, dq);
    renormalize_near_unit(s.q_gyr, cst(3.0), cst(0.5));
  }

  /// Accelerometer in I, low-passed (averaging start-up: gain max(k, 1/n)). Returns whether the
  /// start-up was running at this sample.
  bool lowpass_acc(const V& acc, bool was_resting) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    const V acc_i = rotate(s.q_gyr, acc);
    T k_acc = k.k_acc_stage;
    const bool acc_startup = s.acc_samples < k.acc_init_samples && !s.acc_startup_ended;
    if (acc_startup && s.resting && !was_resting) {
      // A rest declared during start-up: the mean so far was taken in a frame I that drifted with the gyro
      // bias, which no rest had estimated yet (0.5 deg/s for 1.5 s put 0.1-0.2 deg of tilt into the
      // mean at the end of a 3 s still pose, decaying only with the mean). Restart it from the rest
      // detector's accelerometer low-pass, in which the sensor was still, at that low-pass's weight.
      s.acc_lp1 = rotate(s.q_gyr, s.rest_acc_lp);
      s.acc_mean_samples = k.rest_lp_samples;
    }
    if (acc_startup) k_acc = tmax(k_acc, ScalarTraits<T>::reciprocal(s.acc_mean_samples + 1));
    s.acc_samples = inc(s.acc_samples);
    s.acc_mean_samples = inc(s.acc_mean_samples);
    lowpass(s.acc_lp1, acc_i, k_acc);
    if (acc_startup) {
      s.acc_lp2 = s.acc_lp1;  // start-up: the plain running mean (each sample weighs 1/n)
    } else {
      lowpass(s.acc_lp2, s.acc_lp1, k_acc);
    }
    return acc_startup;
  }

  /// Inclination correction: rotate the filtered vector (in E') exactly onto +z. Returns false, with
  /// `corr` untouched, when the vector is too short to carry information.
  bool correct_inclination(Q& corr) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const T one = c1();
    V a_raw = rotate(s.q_incl, s.acc_lp2);
    // Above 4 g per axis (only right after start-up) scale by 1/16 so that the square fits fixed point.
    const T a_max = tmax(tmax(ScalarTraits<T>::abs(a_raw.x), ScalarTraits<T>::abs(a_raw.y)), ScalarTraits<T>::abs(a_raw.z));
    if (a_max > cst(4.0)) {
      const T sixteenth = cst(1.0 / 16.0);
      a_raw = {a_raw.x * sixteenth, a_raw.y * sixteenth, a_raw.z * sixteenth};
    }
    const T a_norm2 = dot(a_raw, a_raw);
    if (!(a_norm2 > cst(1e-4))) return false;  // |a| <= 0.01 g (free fall or zero input: no information)
    // Unit vector first: |a| may be up to ~16 g right after start-up, and squares must fit.
    const T a_inv = one / ScalarTraits<T>::sqrt(a_norm2);
    const V a{a_raw.x * a_inv, a_raw.y * a_inv, a_raw.z * a_inv};
    // Shortest arc a -> z: (1 + a_z, a_y, -a_x, 0), norm^2 = 2 (1 + a_z).
    T w = one + a.z;
    T qx = a.y;
    T qy = -a.x;
    T n2 = w + w;
    if (w < cst(1e-6)) {  // upside down: any horizontal axis; take x
      w = T{};
      qx = one;
      qy = T{};
      n2 = one;
    }
    const T inv = one / ScalarTraits<T>::sqrt(n2);
    corr = {w * inv, qx * inv, qy * inv, T{}};
    s.q_incl = mul(corr, s.q_incl);
    renormalize_near_unit(s.q_incl, cst(3.0), cst(0.5));
    return true;
  }

  /// Bias estimation: a 3-state Kalman filter with sequential scalar measurement updates.
  void estimate_bias(const Q& corr, bool have_corr, bool acc_startup) {
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    // Prediction: the bias may wander; its variance grows (bounded by the initial variance).
    for (int i : {0, 3, 5}) s.bias_p[i] = tmin(s.bias_p[i] + k.bias_p_growth, k.bias_p_init);
    if (params_.motion_bias_estimation) motion_bias_measurement(corr, have_corr, acc_startup);
    if (params_.rest_bias_estimation && s.resting) {
      const T u = k.bias_meas_unscale;
      const T scale = k.rest_meas_gain;
      bias_measurement(V{u, T{}, T{}}, s.rest_gyr_lp.x * scale, k.bias_r_rest);
      bias_measurement(V{T{}, u, T{}}, s.rest_gyr_lp.y * scale, k.bias_r_rest);
      bias_measurement(V{T{}, T{}, u}, s.rest_gyr_lp.z * scale, k.bias_r_rest);
    }
    s.bias_scaled.x = clip(s.bias_scaled.x, k.bias_max_scaled);
    s.bias_scaled.y = clip(s.bias_scaled.y, k.bias_max_scaled);
    s.bias_scaled.z = clip(s.bias_scaled.z, k.bias_max_scaled);
  }

  /// The inclination correction as a bias measurement. The drift of I seen in E' is R (b_true - b).
  /// The inclination correction follows it through the accelerometer low-pass, so it measures
  /// LP(R) b_true - LP(R b): low-pass R and R b the same way.
  void motion_bias_measurement(const Q& corr, bool have_corr, bool acc_startup) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    const T one = c1();
    const Q q6 = mul(s.q_incl, s.q_gyr);
    const T two = cst(2.0);
    const V row0{one - two * (q6.y * q6.y + q6.z * q6.z), two * (q6.x * q6.y - q6.w * q6.z),
                 two * (q6.x * q6.z + q6.w * q6.y)};
    const V row1{two * (q6.x * q6.y + q6.w * q6.z), one - two * (q6.x * q6.x + q6.z * q6.z),
                 two * (q6.y * q6.z - q6.w * q6.x)};
    const T rb0 = dot(row0, s.bias_scaled);
    const T rb1 = dot(row1, s.bias_scaled);
    if (acc_startup) {
      s.rot_lp1[0] = row0;
      s.rot_lp1[1] = row1;
      s.rot_lp2[0] = row0;
      s.rot_lp2[1] = row1;
      s.rb_lp1[0] = s.rb_lp2[0] = rb0;
      s.rb_lp1[1] = s.rb_lp2[1] = rb1;
    } else {
      lowpass(s.rot_lp1[0], row0, k.k_acc_stage);
      lowpass(s.rot_lp1[1], row1, k.k_acc_stage);
      lowpass(s.rot_lp2[0], s.rot_lp1[0], k.k_acc_stage);
      lowpass(s.rot_lp2[1], s.rot_lp1[1], k.k_acc_stage);
      lowpass(s.rb_lp1[0], rb0, k.k_acc_stage);
      lowpass(s.rb_lp1[1], rb1, k.k_acc_stage);
      lowpass(s.rb_lp2[0], s.rb_lp1[0], k.k_acc_stage);
      lowpass(s.rb_lp2[1], s.rb_lp1[1], k.k_acc_stage);
    }
    if (have_corr && !acc_startup && !s.resting) {
      // Correction rotation vector ~ 2 (x, y) [rad]; the drift it removes is minus its rate.
      const T f = k.rate_scale_cbrt;
      const T drift0 = -(clip(corr.x, k.bias_step_max) * f * f * f);
      const T drift1 = -(clip(corr.y, k.bias_step_max) * f * f * f);
      const T u = k.bias_meas_unscale;
      const V h0{s.rot_lp2[0].x * u, s.rot_lp2[0].y * u, s.rot_lp2[0].z * u};
      const V h1{s.rot_lp2[1].x * u, s.rot_lp2[1].y * u, s.rot_lp2[1].z * u};
      bias_measurement(h0, (drift0 + s.rb_lp2[0]) * u, k.bias_r_motion);
      bias_measurement(h1, (drift1 + s.rb_lp2[1]) * u, k.bias_r_motion);
    }
  }

  /// Scalar Kalman update of the (scaled) bias with the measurement y = h . b + noise(r).
  void bias_measurement(const filter_detail::V3<T>& h, T y, T r) {
    OrientationFilterState<T>& s = state_;
    T* p = s.bias_p;
    // ph = P h (P symmetric, upper triangle xx xy xz yy yz zz).
    const V ph{p[0] * h.x + p[1] * h.y + p[2] * h.z, p[1] * h.x + p[3] * h.y + p[4] * h.z,
               p[2] * h.x + p[4] * h.y + p[5] * h.z};
    const T innovation_var = filter_detail::dot(h, ph) + r;
    if (!(innovation_var > T{})) return;
    const T inv = c1() / innovation_var;
    const V gain{ph.x * inv, ph.y * inv, ph.z * inv};
    const T innovation = y - filter_detail::dot(h, s.bias_scaled);
    s.bias_scaled = {s.bias_scaled.x + gain.x * innovation, s.bias_scaled.y + gain.y * innovation,
                     s.bias_scaled.z + gain.z * innovation};
    // P -= (P h)(P h)^T / s: symmetric by construction; keep the diagonal non-negative.
    p[0] = tmax(p[0] - gain.x * ph.x, T{});
    p[1] = p[1] - gain.x * ph.y;
    p[2] = p[2] - gain.x * ph.z;
    p[3] = tmax(p[3] - gain.y * ph.y, T{});
    p[4] = p[4] - gain.y * ph.z;
    p[5] = tmax(p[5] - gain.z * ph.z, T{});
  }

  void update_mag(const Vec3& mag) {
    V me;
    Q q6;
    T norm{};
    T sin_dip{};
    if (!level_field(mag, me, q6, norm, sin_dip)) return;
    detect_mag_disturbance(norm, sin_dip);
    lowpass_heading_rows(q6);
    T gain{};
    bool steady = true;
    if (!heading_gain(gain, steady)) return;
    T pz{};
    if (!correct_heading(me, gain, pz)) return;
    heading_bias_measurement(pz, steady);
  }

  /// The field in E' (me), with its norm [scaled unit] and sin(dip), and q6 = R(sensor -> E').
  /// The first field sets the power-of-two scale. Returns false for a zero or non-finite first field
  /// or a (near) zero field.
  bool level_field(const Vec3& mag, V& me, Q& q6, T& norm, T& sin_dip) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const T one = c1();
    if (!s.mag_seen) {
      const double n = mag.norm();
      if (!(n > 0.0) || !std::isfinite(n)) return false;
      int e = 0;
      (void)std::frexp(n, &e);  // n = f 2^e, f in [0.5, 1)
      s.mag_scale = std::ldexp(1.0, -e);
    }
    const V m{cst(mag.x() * s.mag_scale), cst(mag.y() * s.mag_scale), cst(mag.z() * s.mag_scale)};
    q6 = mul(s.q_incl, s.q_gyr);
    me = rotate(q6, m);
    const T norm2 = dot(me, me);
    if (!(norm2 > cst(1e-8))) return false;
    const T inv_norm = one / ScalarTraits<T>::sqrt(norm2);
    norm = norm2 * inv_norm;
    sin_dip = me.z * inv_norm;
    return true;
  }

  /// Disturbance detection: norm and dip against a slowly adapting reference.
  void detect_mag_disturbance(T norm, T sin_dip) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    if (!s.mag_seen) {
      s.mag_seen = true;
      s.mag_norm_lp = norm;
      s.mag_dip_lp = sin_dip;
      s.mag_ref_norm = norm;
      s.mag_ref_dip = sin_dip;
      s.mag_cand_norm = norm;
      s.mag_cand_dip = sin_dip;
    } else {
      lowpass(s.mag_norm_lp, norm, k.k_mag_current);
      lowpass(s.mag_dip_lp, sin_dip, k.k_mag_current);
    }
    if (s.acc_samples <= k.acc_init_samples) {
      // Inclination still converging: norm and dip in E' are not yet meaningful, so the reference is
      // only taken once the accelerometer start-up is over. Until then the field is trusted.
      s.mag_ref_norm = s.mag_cand_norm = s.mag_norm_lp;
      s.mag_ref_dip = s.mag_cand_dip = s.mag_dip_lp;
      s.mag_disturbed = false;
      s.mag_undisturbed_samples = 0;
      s.mag_cand_samples = 0;
    } else if (params_.mag_disturbance_rejection) {
      compare_with_mag_reference();
    }
  }

  /// The low-passed field against the reference, and a new reference from a stable candidate.
  void compare_with_mag_reference() {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    const bool close_to_ref =
        ScalarTraits<T>::abs(s.mag_norm_lp - s.mag_ref_norm) < k.mag_norm_th * s.mag_ref_norm &&
        ScalarTraits<T>::abs(s.mag_dip_lp - s.mag_ref_dip) < k.mag_dip_th;
    if (close_to_ref) {
      s.mag_undisturbed_samples = inc(s.mag_undisturbed_samples);
      if (s.mag_undisturbed_samples >= k.mag_min_undisturbed_samples) {
        s.mag_disturbed = false;
        lowpass(s.mag_ref_norm, s.mag_norm_lp, k.k_mag_ref);
        lowpass(s.mag_ref_dip, s.mag_dip_lp, k.k_mag_ref);
      }
      if (s.mag_undisturbed_samples >= k.mag_new_first_samples) s.mag_ref_confirmed = true;
    } else {
      s.mag_undisturbed_samples = 0;
      s.mag_disturbed = true;
    }
    // A new, stable field seen during motion (so not just a still sensor near a magnet) replaces it.
    const bool close_to_cand =
        ScalarTraits<T>::abs(s.mag_norm_lp - s.mag_cand_norm) < k.mag_norm_th * s.mag_cand_norm &&
        ScalarTraits<T>::abs(s.mag_dip_lp - s.mag_cand_dip) < k.mag_dip_th;
    if (close_to_cand) {
      lowpass(s.mag_cand_norm, s.mag_norm_lp, k.k_mag_ref);
      lowpass(s.mag_cand_dip, s.mag_dip_lp, k.k_mag_ref);
      const V bias = unscaled_bias();
      const V w{s.last_gyr.x - bias.x, s.last_gyr.y - bias.y, s.last_gyr.z - bias.z};
      if (!(dot(w, w) < k.mag_new_min_gyr2)) s.mag_cand_samples = inc(s.mag_cand_samples);
    } else {
      s.mag_cand_norm = s.mag_norm_lp;
      s.mag_cand_dip = s.mag_dip_lp;
      s.mag_cand_samples = 0;
    }
    const uint32_t needed = s.mag_ref_confirmed ? k.mag_new_samples : k.mag_new_first_samples;
    if (s.mag_disturbed && s.mag_cand_samples >= needed) {
      s.mag_ref_norm = s.mag_cand_norm;
      s.mag_ref_dip = s.mag_cand_dip;
      s.mag_disturbed = false;
      s.mag_ref_confirmed = true;
      s.mag_undisturbed_samples = k.mag_min_undisturbed_samples;
    }
  }

  /// Row 2 of R(sensor -> E') and R2 . bias through the heading correction's own low-pass: in steady
  /// state the correction rate equals LP(R2) b_true - LP(R2 b) (see the inclination counterpart).
  void lowpass_heading_rows(const Q& q6) {
    using namespace filter_detail;
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    const T one = c1();
    const T two = cst(2.0);
    const V row2{two * (q6.x * q6.z - q6.w * q6.y), two * (q6.y * q6.z + q6.w * q6.x),
                 one - two * (q6.x * q6.x + q6.y * q6.y)};
    const T rb2 = dot(row2, s.bias_scaled);
    if (s.mag_samples == 0) {
      s.rot2_lp = row2;
      s.rb2_lp = rb2;
    } else {
      lowpass(s.rot2_lp, row2, k.k_mag);
      lowpass(s.rb2_lp, rb2, k.k_mag);
    }
  }

  /// Heading gain: averaging start-up, zero while rejecting, reduced when forced. `steady` is false
  /// during the start-up. Returns false while the field is rejected (no correction this sample).
  bool heading_gain(T& gain, bool& steady) {
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    gain = k.k_mag;
    steady = true;
    if (s.mag_samples < k.mag_init_samples) {
      gain = tmax(gain, ScalarTraits<T>::reciprocal(s.mag_samples + 1));
      steady = false;
    }
    if (s.mag_disturbed) {
      s.mag_clean_samples = 0;
      if (s.mag_reject_samples < k.mag_max_rejection_samples) {
        ++s.mag_reject_samples;
        return false;
      }
      gain = gain * k.mag_forced_gain_factor;
    } else {
      s.mag_reject_samples =
          s.mag_reject_samples > k.mag_rejection_recovery ? s.mag_reject_samples - k.mag_rejection_recovery : 0;
    }
    return true;
  }

  /// Heading correction about z, trig-free: the fraction `gain` of the rotation that brings the
  /// horizontal field me to north. Sets pz, the z component of that fraction. Returns false when the
  /// field is vertical (no heading information).
  bool correct_heading(const V& me, T gain, T& pz) {
    OrientationFilterState<T>& s = state_;
    const T one = c1();
    // Horizontal field in ENU with the current heading: rotate (x, y) by delta, where
    // cos delta = w^2 - z^2 and sin delta = 2 w z.
    const T hw = s.heading_w;
    const T hz = s.heading_z;
    const T cd = hw * hw - hz * hz;
    const T sd = (hw * hz) + (hw * hz);
    const T mx = cd * me.x - sd * me.y;
    const T my = sd * me.x + cd * me.y;
    const T r2 = mx * mx + my * my;
    if (!(r2 > cst(1e-8))) return false;  // field vertical: no heading information
    const T r = ScalarTraits<T>::sqrt(r2);
    // Rotation by e about z with (mx, my) = r (sin e, cos e) brings the field to north (+y). Its
    // half-angle quaternion is normalize(r + my, mx); |.|^2 = 2 r (r + my).
    T ew = r + my;
    T ez = mx;
    T en2 = (r + r) * ew;
    if (ew < r * cst(1e-6)) {  // field points south: turn 180 deg
      ew = T{};
      ez = one;
      en2 = one;
    }
    const T inv = one / ScalarTraits<T>::sqrt(en2);
    ew = ew * inv;
    ez = ez * inv;
    // Fraction `gain` of that rotation, by normalised linear interpolation from the identity.
    // Its norm^2 is 1 - 2 gain (1 - gain) (1 - ew): close to 1 for the small steady-state gain, so
    // the composed heading is renormalised by the Newton step (exactly only during start-up).
    const T pw = one - gain + gain * ew;
    pz = gain * ez;
    Q heading{pw * hw - pz * hz, T{}, T{}, pw * hz + pz * hw};
    filter_detail::renormalize_near_unit(heading, cst(3.0), cst(0.5));
    s.heading_w = heading.w;
    s.heading_z = heading.z;
    s.mag_samples = inc(s.mag_samples);
    return true;
  }

  /// The heading correction as a bias measurement (about the vertical of E').
  void heading_bias_measurement(T pz, bool steady) {
    OrientationFilterState<T>& s = state_;
    const OrientationFilterCoefficients<T>& k = coeffs_;
    s.mag_clean_samples = steady ? inc(s.mag_clean_samples) : 0;
    if (params_.heading_bias_estimation && params_.motion_bias_estimation && !s.resting &&
        s.mag_clean_samples >= k.mag_bias_settle_samples) {
      // Correction angle ~ 2 pz [rad]; drift = -(its rate); f^3 = 2 kBiasScale / T as for inclination.
      const T fc = k.rate_scale_cbrt;
      const T drift = -(clip(pz, k.bias_step_max) * fc * fc * fc);
      const T u = k.bias_meas_unscale;
      const V h{s.rot2_lp.x * u, s.rot2_lp.y * u, s.rot2_lp.z * u};
      bias_measurement(h, (drift + s.rb2_lp) * u, k.bias_r_motion);
    }
  }

  OrientationFilterParams params_;
  OrientationFilterCoefficients<T> coeffs_;
  OrientationFilterState<T> state_;
  bool sample_period_valid_ = true;
};

}  // namespace elbowcal
