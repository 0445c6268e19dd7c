#include "elbowcal/sim/arm_simulator.hpp"

#include <cmath>
#include <initializer_list>
#include <sstream>

#include "elbowcal/portable_math.hpp"
#include "elbowcal/sim/scalar_linalg.hpp"

namespace elbowcal::sim {

namespace {

// Rodrigues: rotation by angle_rad about the unit axis, R = c I + s [n]x + (1 - c) n n^T (portable trig).
Mat3 rotation(const Vec3& n, double angle_rad) {
  double s = 0.0;
  double c = 0.0;
  portable_sincos_sim(angle_rad, s, c);
  const double t = 1.0 - c;
  Mat3 r;
  r << c + t * n.x() * n.x(), t * n.x() * n.y() - s * n.z(), t * n.x() * n.z() + s * n.y(),
      t * n.x() * n.y() + s * n.z(), c + t * n.y() * n.y(), t * n.y() * n.z() - s * n.x(),
      t * n.x() * n.z() - s * n.y(), t * n.y() * n.z() + s * n.x(), c + t * n.z() * n.z();
  return r;
}

// Builds a chain of rotations from its right end: `tail` is the product of every factor to the right
// of the one being added. For R = H Rot(n, q(t)) T, dR/dt = R [T^T n q']x, so each joint adds
// v q' (v = T^T n) to the body-frame angular rate: exact, no numerical differentiation. Differentiating
// once more, d(T^T)/dt = -[w_T]x T^T with w_T the tail's own body rate (the sum so far), so each joint
// adds v q'' - w_T x (v q') to the body-frame angular acceleration.
struct ChainBuilder {
  Mat3 tail = Mat3::Identity();
  Vec3 body_rate = Vec3::Zero();   // [rad/s], in the chain's final (rightmost) frame
  Vec3 body_accel = Vec3::Zero();  // [rad/s^2], same frame

  void constant(const Mat3& c) { tail = scalar::mul(c, tail); }
  void joint(const Vec3& axis, const Scalar3& angle) {
    const Vec3 v = scalar::mul_transposed(tail, axis);
    const Vec3 term = v * angle.rate;
    body_accel += v * angle.accel - scalar::cross(body_rate, term);
    body_rate += term;
    tail = scalar::mul(rotation(axis, angle.value), tail);
  }
};

// Acceleration in the parent frame of a point fixed at r in a frame with orientation R, body rate w
// and body angular acceleration dw: R (dw x r + w x (w x r)).
Vec3 rigid_point_accel(const Mat3& r_parent, const Vec3& w, const Vec3& dw, const Vec3& r) {
  return scalar::mul(r_parent, Vec3(scalar::cross(dw, r) + scalar::cross(w, scalar::cross(w, r))));
}

// Body frame B (and the upper arm U at zero shoulder angles): x anterior, y up, z to the right.
// At heading 0 the body faces north, so B -> ENU maps x->north, y->up, z->east.
Mat3 body_to_enu_at_heading_zero() {
  Mat3 m;
  m.col(0) = Vec3(0.0, 1.0, 0.0);
  m.col(1) = Vec3(0.0, 0.0, 1.0);
  m.col(2) = Vec3(1.0, 0.0, 0.0);
  return m;
}

bool finite_nonneg(double x) { return std::isfinite(x) && x >= 0.0; }
bool finite_pos(double x) { return std::isfinite(x) && x > 0.0; }

MultiSine draw_multisine(Rng& rng, std::size_t terms, double amplitude, double freq_min_hz, double freq_max_hz) {
  // Random weights normalised to sum 1, so |value| <= amplitude always.
  MultiSine m;
  m.terms = terms;
  double total = 0.0;
  for (std::size_t k = 0; k < terms; ++k) {
    m.amplitude[k] = rng.uniform(0.3, 1.0);
    total += m.amplitude[k];
    m.freq_hz[k] = rng.uniform(freq_min_hz, freq_max_hz);
    m.phase_rad[k] = rng.uniform(0.0, 2.0 * kPi);
  }
  for (std::size_t k = 0; k < terms; ++k) m.amplitude[k] *= amplitude / total;
  return m;
}

// Sum of kSoftTissueTerms sines with frequencies in [freq_min_hz, freq_max_hz] and RMS over time `rms`:
// distinct frequencies give RMS^2 = sum a_k^2 / 2, so the weights are normalised in the 2-norm.
MultiSine draw_band_multisine(Rng& rng, double rms, double freq_min_hz, double freq_max_hz) {
  static_assert(kSoftTissueTerms <= MultiSine::kMaxTerms, "MultiSine holds the soft-tissue terms");
  MultiSine m;
  m.terms = kSoftTissueTerms;
  double sum_sq = 0.0;
  for (std::size_t k = 0; k < m.terms; ++k) {
    m.amplitude[k] = rng.uniform(0.3, 1.0);
    sum_sq += m.amplitude[k] * m.amplitude[k];
    m.freq_hz[k] = rng.uniform(freq_min_hz, freq_max_hz);
    m.phase_rad[k] = rng.uniform(0.0, 2.0 * kPi);
  }
  const double scale = std::sqrt(2.0) * rms / std::sqrt(sum_sq);
  for (std::size_t k = 0; k < m.terms; ++k) m.amplitude[k] *= scale;
  return m;
}

// A sensor's soft-tissue rotation W = exp([theta]x) and its body rate J_r(theta) theta' (the right
// Jacobian: W^T dW/dt = [J_r theta']x), J_r = I - b [theta]x + c [theta]x^2.
struct Wobble {
  Mat3 rotation = Mat3::Identity();
  Vec3 rate_rad_s = Vec3::Zero();
};

Wobble wobble_of(const Vec3& theta, const Vec3& theta_rate) {
  const double x2 = scalar::dot(theta, theta);
  const double x = std::sqrt(x2);
  double a = 0.0;  // sin x / x
  double b = 0.0;  // (1 - cos x) / x^2
  double c = 0.0;  // (x - sin x) / x^3
  if (x < 1e-2) {
    // Series: the closed forms cancel catastrophically near 0; next terms < 3e-16 here.
    a = 1.0 - x2 / 6.0 + x2 * x2 / 120.0;
    b = 0.5 - x2 / 24.0 + x2 * x2 / 720.0;
    c = 1.0 / 6.0 - x2 / 120.0 + x2 * x2 / 5040.0;
  } else {
    double s = 0.0;
    double co = 0.0;
    portable_sincos_sim(x, s, co);
    a = s / x;
    b = (1.0 - co) / x2;
    c = (x - s) / (x2 * x);
  }
  Wobble w;
  // R = I + a K + b K^2 with K^2 = theta theta^T - x^2 I.
  const double diag = 1.0 - b * x2;
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) w.rotation(i, j) = b * theta[i] * theta[j] + (i == j ? diag : 0.0);
  }
  w.rotation(0, 1) -= a * theta[2];
  w.rotation(1, 0) += a * theta[2];
  w.rotation(0, 2) += a * theta[1];
  w.rotation(2, 0) -= a * theta[1];
  w.rotation(1, 2) -= a * theta[0];
  w.rotation(2, 1) += a * theta[0];
  const Vec3 k_rate = scalar::cross(theta, theta_rate);
  w.rate_rad_s = theta_rate - b * k_rate + c * scalar::cross(theta, k_rate);
  return w;
}

Vec3 perpendicular_offset(Rng& rng, const Vec3& bone_axis, double radius_m) {
  const Vec3 helper = std::abs(bone_axis.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitZ();
  const Vec3 p1 = scalar::normalized(scalar::cross(bone_axis, helper));
  const Vec3 p2 = scalar::cross(bone_axis, p1);
  const double around = rng.uniform(0.0, 2.0 * kPi);
  return radius_m * (portable_cos_sim(around) * p1 + portable_sin_sim(around) * p2);
}

}  // namespace

const char* to_string(Sensor s) { return s == Sensor::upper ? "upper" : "fore"; }

const char* to_string(PhaseKind k) {
  switch (k) {
    case PhaseKind::still: return "still";
    case PhaseKind::flexion_only: return "flexion-only";
    case PhaseKind::pronation_only: return "pronation-only";
  }
  return "?";
}

std::string validate(const SimParams& p) {
  std::ostringstream err;
  if (!finite_pos(p.duration_s) || p.duration_s > 1e6) {
    err << "duration_s must be in (0, 1e6] s, got " << p.duration_s;
  } else if (!std::isfinite(p.rate_hz) || p.rate_hz < 1.0 || p.rate_hz > 10000.0) {
    err << "rate_hz must be in [1, 10000] Hz, got " << p.rate_hz;
  } else if (p.duration_s * p.rate_hz > 1e9) {
    err << "duration_s * rate_hz must not exceed 1e9 samples";
  } else if (!finite_nonneg(p.rest_s)) {
    err << "rest_s must be finite and >= 0, got " << p.rest_s;
  } else if (!finite_nonneg(p.noise.gyro_noise_rad_s) || !finite_nonneg(p.noise.gyro_bias_max_rad_s) ||
             !finite_nonneg(p.noise.gyro_bias_walk_rad_s_sqrt_s) || !finite_nonneg(p.noise.acc_noise_m_s2) ||
             !finite_nonneg(p.noise.acc_bias_max_m_s2) || !finite_nonneg(p.noise.mag_noise_uT)) {
    err << "noise parameters must be finite and >= 0";
  } else if (!p.earth_field_uT.allFinite() || p.earth_field_uT.norm() <= 0.0) {
    err << "earth_field_uT must be finite and non-zero";
  } else if (p.mag_disturbance_count > kMaxMagDisturbances) {
    err << "at most " << kMaxMagDisturbances << " magnetic disturbances, got " << p.mag_disturbance_count;
  } else if (!std::isfinite(p.soft_tissue.amplitude_deg) || p.soft_tissue.amplitude_deg < 0.0 ||
             p.soft_tissue.amplitude_deg > 10.0) {
    err << "soft_tissue.amplitude_deg must be in [0, 10] deg, got " << p.soft_tissue.amplitude_deg;
  } else if (!std::isfinite(p.soft_tissue.centre_hz) || p.soft_tissue.centre_hz <= 0.0 ||
             p.soft_tissue.centre_hz > 100.0) {
    err << "soft_tissue.centre_hz must be in (0, 100] Hz, got " << p.soft_tissue.centre_hz;
  } else if (!std::isfinite(p.soft_tissue.relative_bandwidth) || p.soft_tissue.relative_bandwidth < 0.0 ||
             p.soft_tissue.relative_bandwidth > 0.9) {
    err << "soft_tissue.relative_bandwidth must be in [0, 0.9], got " << p.soft_tissue.relative_bandwidth;
  } else if (p.soft_tissue.amplitude_deg > 0.0 &&
             p.soft_tissue.centre_hz * (1.0 + p.soft_tissue.relative_bandwidth) >= 0.5 * p.rate_hz) {
    // The samples of next() would alias the wobble.
    err << "soft_tissue band up to " << p.soft_tissue.centre_hz * (1.0 + p.soft_tissue.relative_bandwidth)
        << " Hz must stay below half of rate_hz (" << 0.5 * p.rate_hz << " Hz)";
  } else if (!std::isfinite(p.motion.speed) || p.motion.speed <= 0.0 || p.motion.speed > 10.0) {
    err << "motion.speed must be in (0, 10], got " << p.motion.speed;
  } else if (!finite_pos(p.motion.ramp_s)) {
    err << "motion.ramp_s must be > 0, got " << p.motion.ramp_s;
  } else if (!finite_pos(p.geometry.upper_arm_length_m) || !finite_nonneg(p.geometry.imu1_from_shoulder_m) ||
             !finite_nonneg(p.geometry.imu2_from_elbow_m) || !finite_nonneg(p.geometry.skin_offset_m) ||
             !finite_nonneg(p.geometry.shoulder_from_trunk_axis_m) ||
             !finite_nonneg(p.geometry.flexion_axis_tilt_max_deg) ||
             !finite_nonneg(p.geometry.pronation_axis_tilt_max_deg)) {
    err << "geometry parameters must be finite and >= 0 (upper_arm_length_m > 0)";
  } else {
    const MotionParams& m = p.motion;
    const double values[] = {m.flexion_range_deg, m.pronation_amplitude_deg, m.elbow_freq_min_hz,
                             m.elbow_freq_max_hz, m.shoulder_flexion_amplitude_deg,
                             m.shoulder_abduction_amplitude_deg, m.shoulder_rotation_amplitude_deg,
                             m.shoulder_freq_min_hz, m.shoulder_freq_max_hz, m.heading_amplitude_deg,
                             m.heading_freq_min_hz, m.heading_freq_max_hz, m.trunk_sway_m,
                             m.trunk_sway_freq_min_hz, m.trunk_sway_freq_max_hz, m.zero_upper_arm_tilt_max_deg,
                             m.zero_humeral_rotation_max_deg, m.zero_flexion_min_deg, m.zero_flexion_max_deg,
                             m.zero_pronation_max_deg};
    for (double v : values) {
      if (!finite_nonneg(v)) {
        err << "motion parameters must be finite and >= 0";
        break;
      }
    }
    if (err.tellp() == 0) {
      if (m.elbow_freq_min_hz > m.elbow_freq_max_hz || m.shoulder_freq_min_hz > m.shoulder_freq_max_hz ||
          m.heading_freq_min_hz > m.heading_freq_max_hz || m.trunk_sway_freq_min_hz > m.trunk_sway_freq_max_hz ||
          m.zero_flexion_min_deg > m.zero_flexion_max_deg) {
        err << "motion ranges must have min <= max";
      }
    }
    if (err.tellp() == 0 && m.phase_count > kMaxMotionPhases) {
      err << "at most " << kMaxMotionPhases << " motion phases, got " << m.phase_count;
    }
    const double motion_on_s = p.rest_s + m.ramp_s / m.speed;
    for (std::size_t i = 0; err.tellp() == 0 && i < m.phase_count && i < kMaxMotionPhases; ++i) {
      const MotionPhase& ph = m.phases[i];
      if (!finite_nonneg(ph.start_s) || !finite_pos(ph.duration_s) || !finite_nonneg(ph.edge_s)) {
        err << "motion phase " << i + 1 << ": start_s >= 0, duration_s > 0 and edge_s >= 0 required";
      } else if (ph.start_s < motion_on_s) {
        err << "motion phase " << i + 1 << ": must start after the start ramp, at or after " << motion_on_s
            << " s, got " << ph.start_s;
      }
      for (std::size_t j = 0; err.tellp() == 0 && j < i; ++j) {
        const MotionPhase& q = m.phases[j];
        if (ph.start_s < q.start_s + q.duration_s && q.start_s < ph.start_s + ph.duration_s) {
          err << "motion phases " << j + 1 << " and " << i + 1 << " overlap";
        }
      }
    }
    for (std::size_t i = 0; err.tellp() == 0 && i < p.mag_disturbance_count; ++i) {
      const MagDisturbance& d = p.mag_disturbances[i];
      if (!finite_nonneg(d.start_s) || !finite_pos(d.duration_s) || !finite_nonneg(d.edge_s)) {
        err << "mag disturbance " << i + 1 << ": start_s >= 0, duration_s > 0 and edge_s >= 0 required";
      } else if (!std::isfinite(d.angle_deg) || std::abs(d.angle_deg) > 180.0) {
        err << "mag disturbance " << i + 1 << ": angle_deg must be in [-180, 180], got " << d.angle_deg;
      } else if (!d.axis_enu.allFinite() || d.axis_enu.norm() < 1e-9) {
        err << "mag disturbance " << i + 1 << ": axis_enu must be finite and non-zero";
      }
    }
  }
  return err.str();
}

struct ArmSimulator::Pose {
  Mat3 imu1_to_enu = Mat3::Identity();       // R(E<-S1)
  Mat3 imu2_to_enu = Mat3::Identity();       // R(E<-S2)
  Vec3 imu1_rate_rad_s = Vec3::Zero();       // body frame of S1
  Vec3 imu2_rate_rad_s = Vec3::Zero();       // body frame of S2
  Vec3 imu1_position_m = Vec3::Zero();       // ENU
  Vec3 imu2_position_m = Vec3::Zero();       // ENU
  Vec3 imu1_accel_m_s2 = Vec3::Zero();       // linear acceleration, ENU
  Vec3 imu2_accel_m_s2 = Vec3::Zero();       // linear acceleration, ENU
  Vec3 imu1_wobble_rad = Vec3::Zero();       // soft-tissue rotation vector, S1
  Vec3 imu2_wobble_rad = Vec3::Zero();       // soft-tissue rotation vector, S2
  double flexion_offset_rad = 0.0;           // theta_f - zero
  double pronation_offset_rad = 0.0;         // theta_p - zero
  bool still = false;                        // no coordinate moves
};

ArmSimulator::ArmSimulator(const SimParams& params)
    : params_(params),
      valid_(validate(params).empty()),
      noise_upper_(params.noise, mix_seed(params.seed, 1)),
      noise_fore_(params.noise, mix_seed(params.seed, 2)) {
  // Every constant comes from one stream in a fixed order; the side, the noise and the magnetometer
  // settings do not change it, so those can be varied on identical motion.
  Rng rng(mix_seed(params.seed, 0));
  const ArmGeometry& g = params_.geometry;
  const MotionParams& m = params_.motion;

  model_.mounting_upper = rng.rotation();
  model_.mounting_fore = rng.rotation();
  model_.flexion_axis_segment = rng.tilted(Vec3::UnitZ(), g.flexion_axis_tilt_max_deg * kRadPerDeg);
  model_.pronation_axis_segment = rng.tilted(Vec3::UnitY(), g.pronation_axis_tilt_max_deg * kRadPerDeg);
  model_.imu1_position_segment_m =
      Vec3(0.0, -g.imu1_from_shoulder_m, 0.0) + perpendicular_offset(rng, Vec3::UnitY(), g.skin_offset_m);
  model_.imu2_position_segment_m =
      Vec3(0.0, -g.imu2_from_elbow_m, 0.0) + perpendicular_offset(rng, Vec3::UnitY(), g.skin_offset_m);

  // Zero pose: upper arm near vertical, elbow slightly flexed, forearm below horizontal.
  const double tilt = m.zero_upper_arm_tilt_max_deg * kRadPerDeg * std::sqrt(rng.uniform01());
  const double tilt_dir = rng.uniform(0.0, 2.0 * kPi);
  model_.shoulder_zero_rad[0] = tilt * portable_cos_sim(tilt_dir);
  model_.shoulder_zero_rad[1] = tilt * portable_sin_sim(tilt_dir);
  model_.shoulder_zero_rad[2] = rng.uniform(-1.0, 1.0) * m.zero_humeral_rotation_max_deg * kRadPerDeg;
  model_.flexion_zero_rad = rng.uniform(m.zero_flexion_min_deg, m.zero_flexion_max_deg) * kRadPerDeg;
  model_.pronation_zero_rad = rng.uniform(-1.0, 1.0) * m.zero_pronation_max_deg * kRadPerDeg;
  model_.heading_zero_rad = rng.uniform(0.0, 2.0 * kPi);

  // Elbow near 1 Hz: flexion = range/2 * (1 + sum of sines with weights summing to 1) stays in
  // [0, range] above the zero pose; pronation is +-amplitude about it.
  const double half_range = 0.5 * m.flexion_range_deg * kRadPerDeg;
  model_.flexion_mean_rad = half_range;
  model_.flexion = draw_multisine(rng, 3, half_range, m.elbow_freq_min_hz, m.elbow_freq_max_hz);
  model_.pronation =
      draw_multisine(rng, 3, m.pronation_amplitude_deg * kRadPerDeg, m.elbow_freq_min_hz, m.elbow_freq_max_hz);
  const double shoulder_amp[3] = {m.shoulder_flexion_amplitude_deg, m.shoulder_abduction_amplitude_deg,
                                  m.shoulder_rotation_amplitude_deg};
  for (int i = 0; i < 3; ++i) {
    model_.shoulder[i] =
        draw_multisine(rng, 2, shoulder_amp[i] * kRadPerDeg, m.shoulder_freq_min_hz, m.shoulder_freq_max_hz);
  }
  model_.heading = draw_multisine(rng, 2, m.heading_amplitude_deg * kRadPerDeg, m.heading_freq_min_hz,
                                  m.heading_freq_max_hz);
  for (int i = 0; i < 3; ++i) {
    const double amp = i == 2 ? 0.4 * m.trunk_sway_m : m.trunk_sway_m;
    model_.trunk_sway[i] = draw_multisine(rng, 2, amp, m.trunk_sway_freq_min_hz, m.trunk_sway_freq_max_hz);
  }

  // Soft tissue from a stream of its own, drawn whatever the amplitude: the other streams, and so every
  // rigid recording, stay as they were; amplitude only scales one fixed wobble shape.
  Rng wobble_rng(mix_seed(params.seed, 3));
  const SoftTissueParams& st = params_.soft_tissue;
  const double wobble_rms_rad = st.amplitude_deg * kRadPerDeg;
  const double wobble_lo_hz = st.centre_hz * (1.0 - st.relative_bandwidth);
  const double wobble_hi_hz = st.centre_hz * (1.0 + st.relative_bandwidth);
  for (std::array<MultiSine, 3>* axes : {&model_.wobble_upper, &model_.wobble_fore}) {
    for (MultiSine& axis : *axes) axis = draw_band_multisine(wobble_rng, wobble_rms_rad, wobble_lo_hz, wobble_hi_hz);
  }

  if (valid_) {
    sample_count_ = static_cast<std::size_t>(std::floor(params_.duration_s * params_.rate_hz + 1e-6));
  }
}

Vec3 ArmSimulator::flexion_axis_imu1() const {
  return scalar::mul_transposed(scalar::to_matrix(model_.mounting_upper), model_.flexion_axis_segment);
}

Vec3 ArmSimulator::pronation_axis_imu2() const {
  return scalar::mul_transposed(scalar::to_matrix(model_.mounting_fore), model_.pronation_axis_segment);
}

ArmSimulator::Pose ArmSimulator::pose_at(double t_s) const {
  const MotionParams& m = params_.motion;
  const double speed = m.speed;
  const double tau = t_s - params_.rest_s;  // time since motion onset
  const Scalar3 ramp = smooth_ramp(tau, m.ramp_s / speed);

  Pose pose;
  // Motion time of each coordinate group: tau minus the time paused by the phases that stop it
  // (s' = 1 - window, s'' = -window').
  Scalar3 arm_time{tau, 1.0, 0.0};
  Scalar3 flexion_time = arm_time;
  Scalar3 pronation_time = arm_time;
  for (std::size_t i = 0; i < m.phase_count && i < kMaxMotionPhases; ++i) {
    const MotionPhase& ph = m.phases[i];
    const Scalar3 paused = smooth_window_integral(t_s, ph.start_s, ph.duration_s, ph.edge_s);
    auto pause = [&](Scalar3& time) {
      time.value -= paused.value;
      time.rate -= paused.rate;
      time.accel -= paused.accel;
    };
    if (ph.kind == PhaseKind::still) pause(arm_time);
    if (ph.kind != PhaseKind::flexion_only) pause(flexion_time);
    if (ph.kind != PhaseKind::pronation_only) pause(pronation_time);
  }

  // q(t) = zero + ramp(tau) * (mean + motion(s(t))): C2 at the onset because ramp, ramp' and ramp''
  // vanish there; the chain rule through s(t) gives the rates.
  auto ramped = [&](double zero, double mean, const MultiSine& motion, const Scalar3& time) {
    Scalar3 out;
    out.value = zero;
    if (ramp.value == 0.0) return out;
    const Scalar3 ms = motion.at(time.value, speed);
    const double v = mean + ms.value;
    const double v_rate = ms.rate * time.rate;
    const double v_accel = ms.accel * time.rate * time.rate + ms.rate * time.accel;
    out.value = zero + ramp.value * v;
    out.rate = ramp.rate * v + ramp.value * v_rate;
    out.accel = ramp.accel * v + 2.0 * ramp.rate * v_rate + ramp.value * v_accel;
    return out;
  };

  const Scalar3 heading = ramped(model_.heading_zero_rad, 0.0, model_.heading, arm_time);
  const Scalar3 sh_flex = ramped(model_.shoulder_zero_rad[0], 0.0, model_.shoulder[0], arm_time);
  const Scalar3 sh_abd = ramped(model_.shoulder_zero_rad[1], 0.0, model_.shoulder[1], arm_time);
  const Scalar3 sh_rot = ramped(model_.shoulder_zero_rad[2], 0.0, model_.shoulder[2], arm_time);
  const Scalar3 flexion = ramped(model_.flexion_zero_rad, model_.flexion_mean_rad, model_.flexion, flexion_time);
  const Scalar3 pronation = ramped(model_.pronation_zero_rad, 0.0, model_.pronation, pronation_time);
  pose.still = ramp.value == 0.0 ||
               (arm_time.rate == 0.0 && flexion_time.rate == 0.0 && pronation_time.rate == 0.0 && ramp.rate == 0.0);

  pose.flexion_offset_rad = flexion.value - model_.flexion_zero_rad;
  pose.pronation_offset_rad = pronation.value - model_.pronation_zero_rad;
  if (ramp.value == 0.0) {
    pose.flexion_offset_rad = 0.0;  // exactly zero during the rest
    pose.pronation_offset_rad = 0.0;
  }

  const Mat3 body0 = body_to_enu_at_heading_zero();

  // Upper arm in earth: heading about ENU z, then shoulder flexion (about B's z, to the right),
  // abduction (about x, anterior) and humeral rotation (about y, along the humerus).
  auto add_upper_arm = [&](ChainBuilder& c) {
    c.joint(Vec3::UnitY(), sh_rot);
    c.joint(Vec3::UnitX(), sh_abd);
    c.joint(Vec3::UnitZ(), sh_flex);
    c.constant(body0);
    c.joint(Vec3::UnitZ(), heading);
  };
  ChainBuilder upper_arm;  // R(E<-U), body rate and acceleration in U
  add_upper_arm(upper_arm);
  // Elbow: R(U<-F) = Rot(a_U, theta_f) * Rot(b_F, theta_p): flexion about a fixed in U, pronation
  // about b fixed in F.
  ChainBuilder forearm;  // R(E<-F), body rate and acceleration in F
  forearm.joint(model_.pronation_axis_segment, pronation);
  forearm.joint(model_.flexion_axis_segment, flexion);
  add_upper_arm(forearm);
  ChainBuilder body;  // R(E<-B), body rate and acceleration in B
  body.constant(body0);
  body.joint(Vec3::UnitZ(), heading);

  // Sensors are fixed in their segments: R(E<-S) = R(E<-segment) M, rate M^T w.
  const Mat3 imu1_to_upper = scalar::to_matrix(model_.mounting_upper);
  const Mat3 imu2_to_fore = scalar::to_matrix(model_.mounting_fore);
  pose.imu1_to_enu = scalar::mul(upper_arm.tail, imu1_to_upper);
  pose.imu2_to_enu = scalar::mul(forearm.tail, imu2_to_fore);
  pose.imu1_rate_rad_s = scalar::mul_transposed(imu1_to_upper, upper_arm.body_rate);
  pose.imu2_rate_rad_s = scalar::mul_transposed(imu2_to_fore, forearm.body_rate);

  // Soft tissue: R(seg<-S) = M W(t), W rotating about axes fixed in the sensor, so R(E<-S) gains W on the
  // right and the rate becomes W^T (M^T w_seg) + J_r theta'. The sensor rotates about its own origin:
  // the wobble's translation (a pivot offset h adds about h theta'' of acceleration) is not modelled, and
  // the accelerometer sees the segment point's specific force rotated by W (physical_at). Off: the rigid
  // expressions above stay untouched, bit for bit.
  if (params_.soft_tissue.amplitude_deg > 0.0) {
    // Gate: the start ramp times (1 - window) of each still phase, with its rate (product rule).
    double gate = ramp.value;
    double gate_rate = ramp.rate;
    for (std::size_t i = 0; i < m.phase_count && i < kMaxMotionPhases; ++i) {
      const MotionPhase& ph = m.phases[i];
      if (ph.kind != PhaseKind::still) continue;
      const Scalar3 window = smooth_window_integral(t_s, ph.start_s, ph.duration_s, ph.edge_s);
      gate_rate = gate_rate * (1.0 - window.rate) - gate * window.accel;
      gate *= 1.0 - window.rate;
    }
    auto apply = [&](const std::array<MultiSine, 3>& axes, Mat3& sensor_to_enu, Vec3& rate_rad_s, Vec3& theta) {
      if (gate == 0.0 && gate_rate == 0.0) return;  // rest or still: exactly rigid
      Vec3 theta_rate;
      for (int i = 0; i < 3; ++i) {
        const Scalar3 v = axes[i].at(t_s, 1.0);  // tissue frequency, not scaled by the motion speed
        theta[i] = gate * v.value;
        theta_rate[i] = gate_rate * v.value + gate * v.rate;
      }
      const Wobble w = wobble_of(theta, theta_rate);
      sensor_to_enu = scalar::mul(sensor_to_enu, w.rotation);
      rate_rad_s = Vec3(scalar::mul_transposed(w.rotation, rate_rad_s) + w.rate_rad_s);
    };
    apply(model_.wobble_upper, pose.imu1_to_enu, pose.imu1_rate_rad_s, pose.imu1_wobble_rad);
    apply(model_.wobble_fore, pose.imu2_to_enu, pose.imu2_rate_rad_s, pose.imu2_wobble_rad);
  }

  // Positions: the trunk sways, the shoulder sits on a circle around the trunk's vertical axis.
  Vec3 trunk = model_.trunk_centre_m;
  Vec3 trunk_accel = Vec3::Zero();
  for (int i = 0; i < 3; ++i) {
    const Scalar3 c = ramped(model_.trunk_centre_m[i], 0.0, model_.trunk_sway[i], arm_time);
    trunk[i] = c.value;
    trunk_accel[i] = c.accel;
  }
  const double side_sign = params_.side == ArmSide::right ? 1.0 : -1.0;
  const Vec3 shoulder_in_body(0.0, 0.45, side_sign * params_.geometry.shoulder_from_trunk_axis_m);
  const Vec3 elbow_in_upper(0.0, -params_.geometry.upper_arm_length_m, 0.0);
  const Vec3 shoulder = trunk + scalar::mul(body.tail, shoulder_in_body);
  const Vec3 elbow = shoulder + scalar::mul(upper_arm.tail, elbow_in_upper);
  pose.imu1_position_m = shoulder + scalar::mul(upper_arm.tail, model_.imu1_position_segment_m);
  pose.imu2_position_m = elbow + scalar::mul(forearm.tail, model_.imu2_position_segment_m);

  // Linear accelerations, analytic: each point's acceleration relative to its segment's origin is a
  // rigid-body term; the origins chain trunk -> shoulder -> elbow.
  const Vec3 shoulder_accel =
      trunk_accel + rigid_point_accel(body.tail, body.body_rate, body.body_accel, shoulder_in_body);
  pose.imu1_accel_m_s2 = shoulder_accel + rigid_point_accel(upper_arm.tail, upper_arm.body_rate, upper_arm.body_accel,
                                                            model_.imu1_position_segment_m);
  const Vec3 elbow_accel =
      shoulder_accel + rigid_point_accel(upper_arm.tail, upper_arm.body_rate, upper_arm.body_accel, elbow_in_upper);
  pose.imu2_accel_m_s2 = elbow_accel + rigid_point_accel(forearm.tail, forearm.body_rate, forearm.body_accel,
                                                         model_.imu2_position_segment_m);
  return pose;
}

Vec3 ArmSimulator::field_at(Sensor sensor, double t_s, double& angle_deg) const {
  Vec3 field = params_.earth_field_uT;
  angle_deg = 0.0;
  for (std::size_t i = 0; i < params_.mag_disturbance_count && i < kMaxMagDisturbances; ++i) {
    const MagDisturbance& d = params_.mag_disturbances[i];
    if (d.sensor != sensor) continue;
    const double w = smooth_window(t_s, d.start_s, d.duration_s, d.edge_s);
    if (w == 0.0) continue;
    const double angle = w * d.angle_deg;
    field = scalar::mul(rotation(scalar::normalized(d.axis_enu), angle * kRadPerDeg), field);
    angle_deg += angle;
  }
  return field;
}

PhysicalState ArmSimulator::physical_at(double t_s) const {
  PhysicalState st;
  st.t_s = t_s;
  st.resting = t_s < params_.rest_s;
  const Pose pose = pose_at(t_s);
  st.still = pose.still;

  const Vec3 gravity_up(0.0, 0.0, kGravity_m_s2);

  st.upper.orientation = scalar::to_quat(pose.imu1_to_enu);
  st.fore.orientation = scalar::to_quat(pose.imu2_to_enu);
  st.upper.gyr_rad_s = pose.imu1_rate_rad_s;
  st.fore.gyr_rad_s = pose.imu2_rate_rad_s;
  st.upper.acc_m_s2 = scalar::mul_transposed(pose.imu1_to_enu, Vec3(pose.imu1_accel_m_s2 + gravity_up));
  st.fore.acc_m_s2 = scalar::mul_transposed(pose.imu2_to_enu, Vec3(pose.imu2_accel_m_s2 + gravity_up));
  st.upper.position_m = pose.imu1_position_m;
  st.fore.position_m = pose.imu2_position_m;
  st.upper.wobble_rad = pose.imu1_wobble_rad;
  st.fore.wobble_rad = pose.imu2_wobble_rad;
  st.upper.mag_uT = scalar::mul_transposed(pose.imu1_to_enu, field_at(Sensor::upper, t_s, st.upper.mag_disturbance_deg));
  st.fore.mag_uT = scalar::mul_transposed(pose.imu2_to_enu, field_at(Sensor::fore, t_s, st.fore.mag_disturbance_deg));

  const double side_sign = params_.side == ArmSide::right ? 1.0 : -1.0;
  st.flexion_true_deg = pose.flexion_offset_rad * kDegPerRad;
  st.pronation_true_deg = side_sign * pose.pronation_offset_rad * kDegPerRad;
  st.flexion_joint_deg = (model_.flexion_zero_rad + pose.flexion_offset_rad) * kDegPerRad;
  st.pronation_joint_deg = (model_.pronation_zero_rad + pose.pronation_offset_rad) * kDegPerRad;
  return st;
}

bool ArmSimulator::next(SimSample& out) {
  if (!valid_ || next_index_ >= sample_count_) return false;
  const double t_s = static_cast<double>(next_index_) / params_.rate_hz;
  const double dt_s = 1.0 / params_.rate_hz;
  ++next_index_;
  out.truth = physical_at(t_s);
  out.imu.t_s = t_s;
  out.imu.upper = noise_upper_.apply(out.truth.upper.gyr_rad_s, out.truth.upper.acc_m_s2, out.truth.upper.mag_uT,
                                     params_.mag_enabled, dt_s);
  out.imu.fore = noise_fore_.apply(out.truth.fore.gyr_rad_s, out.truth.fore.acc_m_s2, out.truth.fore.mag_uT,
                                   params_.mag_enabled, dt_s);
  return true;
}

}  // namespace elbowcal::sim
