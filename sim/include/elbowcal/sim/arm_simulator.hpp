// ArmSimulator: an IMU pair across a 2-DoF elbow (docs/simulator.md). IMU1 is strapped to the upper
// arm, IMU2 to the forearm, each at a uniformly random orientation. The elbow has a flexion axis fixed
// in the upper arm and a pronation axis fixed in the forearm, each tilted randomly from the anatomical
// direction. The wearer rests in a zero pose, then both joint axes move near 1 Hz while the whole arm
// moves slowly in earth. Optionally each sensor wobbles on its segment (SoftTissueParams, default off).
// OS-free: no files, no printing; deterministic from the seed.
//
// Two ways to read it:
//  - physical_at(t): the noise-free physical truth at any time (angular rates, specific forces,
//    magnetic field in each sensor frame, orientations, joint angles). The firmware's chip models call
//    it at their own sample times and add their own errors (see ImuNoise).
//  - next(): the noisy samples at rate_hz, as written to a recording, with their truth.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

#include "elbowcal/sim/imu_noise.hpp"
#include "elbowcal/sim/random.hpp"
#include "elbowcal/sim/trajectory.hpp"
#include "elbowcal/tracker.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::sim {

enum class Sensor : uint8_t { upper, fore };
const char* to_string(Sensor s);

/// A magnetic disturbance: the field seen at one sensor is rotated about a fixed earth axis by
/// angle_deg, with smooth onset and offset (edge_s each) inside [start_s, start_s + duration_s].
struct MagDisturbance {
  Sensor sensor = Sensor::fore;     ///< which sensor sees it
  double start_s = 0.0;             ///< window start [s]
  double duration_s = 0.0;          ///< window length including both edges [s]
  double angle_deg = 0.0;           ///< full rotation of the field inside the window [deg]
  double edge_s = 1.0;              ///< onset and offset time each [s]; clamped to duration_s / 2
  Vec3 axis_enu = Vec3::UnitZ();    ///< rotation axis in ENU; default vertical = a pure heading error
};

/// A phase of restricted motion after the start (for tests of the estimator's hold logic).
enum class PhaseKind : uint8_t {
  still,           ///< everything pauses: both segments (and the trunk) still, in whatever pose
  flexion_only,    ///< pronation pauses: the relative motion is about the flexion axis only
  pronation_only,  ///< flexion pauses: the relative motion is about the pronation axis only
};
const char* to_string(PhaseKind k);

/// The paused coordinates' motion time stands still inside [start_s, start_s + duration_s], with
/// smooth edges; afterwards they resume exactly where they stopped (the trajectory is time-shifted by
/// duration_s - edge_s), so every coordinate stays C2.
struct MotionPhase {
  PhaseKind kind = PhaseKind::still;
  double start_s = 0.0;     ///< [s]; must be after the start ramp (rest_s + ramp_s / speed)
  double duration_s = 0.0;  ///< including both edges [s]
  double edge_s = 1.0;      ///< slow-down and speed-up time each [s]; clamped to duration_s / 2
};

constexpr std::size_t kMaxMotionPhases = 4;

/// Body and mounting geometry [m] and the randomisation ranges of the joint axes [deg].
struct ArmGeometry {
  double upper_arm_length_m = 0.30;           ///< shoulder to elbow joint centre [m]
  double imu1_from_shoulder_m = 0.15;         ///< IMU1 along the humerus below the shoulder [m]
  double imu2_from_elbow_m = 0.20;            ///< IMU2 along the forearm distal of the elbow [m]
  double skin_offset_m = 0.04;                ///< sensors sit this far off the bone axis [m]
  double shoulder_from_trunk_axis_m = 0.18;   ///< lateral shoulder offset from the trunk's vertical axis [m]
  double flexion_axis_tilt_max_deg = 5.0;     ///< flexion axis = U's +z tilted by up to this [deg]
  double pronation_axis_tilt_max_deg = 10.0;  ///< pronation axis = F's +y tilted by up to this [deg]
};

/// Motion: rest, a smooth start, then near-1 Hz elbow motion and slow whole-arm motion.
struct MotionParams {
  double speed = 1.0;                         ///< multiplies every frequency; ramp_s is divided by it
  double ramp_s = 1.5;                        ///< smooth start of motion after the rest [s] (at speed 1)
  double flexion_range_deg = 100.0;           ///< flexion moves in [zero, zero + range] [deg]
  double pronation_amplitude_deg = 60.0;      ///< pronation moves in +-this around the zero pose [deg]
  double elbow_freq_min_hz = 0.6;             ///< elbow multi-sine frequencies drawn from [min, max] [Hz]
  double elbow_freq_max_hz = 1.4;             ///< [Hz]
  double shoulder_flexion_amplitude_deg = 35.0;    ///< upper arm swing forward/back [deg]
  double shoulder_abduction_amplitude_deg = 30.0;  ///< upper arm swing sideways [deg]
  double shoulder_rotation_amplitude_deg = 30.0;   ///< humeral rotation [deg]
  double shoulder_freq_min_hz = 0.05;         ///< [Hz]
  double shoulder_freq_max_hz = 0.25;         ///< [Hz]
  double heading_amplitude_deg = 60.0;        ///< body heading swing about the vertical [deg]
  double heading_freq_min_hz = 0.02;          ///< [Hz]
  double heading_freq_max_hz = 0.06;          ///< [Hz]
  double trunk_sway_m = 0.05;                 ///< horizontal trunk sway amplitude (vertical: 40 %) [m]
  double trunk_sway_freq_min_hz = 0.1;        ///< [Hz]
  double trunk_sway_freq_max_hz = 0.3;        ///< [Hz]
  double zero_upper_arm_tilt_max_deg = 15.0;  ///< zero pose: upper arm within this of vertical [deg]
  double zero_humeral_rotation_max_deg = 30.0;///< zero pose: humeral rotation in +-this [deg]
  double zero_flexion_min_deg = 5.0;          ///< zero pose elbow flexion in [min, max] [deg]
  double zero_flexion_max_deg = 30.0;         ///< [deg]
  double zero_pronation_max_deg = 30.0;       ///< zero pose pronation in +-this [deg]
  std::array<MotionPhase, kMaxMotionPhases> phases{};  ///< restricted-motion phases, non-overlapping
  std::size_t phase_count = 0;                ///< used entries of phases
};

constexpr std::size_t kMaxMagDisturbances = 4;

/// Soft-tissue (wobbling mount) artefact: each sensor rocks on its segment by a small rotation W(t),
/// R(segment<-sensor) = mounting * W(t), W = exp([theta]x) with theta (in the sensor frame) a sum of
/// kSoftTissueTerms sines per axis, frequencies uniform in centre_hz * [1 - rel, 1 + rel], random phases
/// and weights from a stream of its own (independent per IMU and axis). The wobble is excited by motion:
/// it fades in with the start ramp, is zero in the rest and in still phases. --speed does not scale it
/// (a property of the tissue). Truth angles and truth axes are the joint's: they exclude the wobble.
struct SoftTissueParams {
  double amplitude_deg = 0.0;         ///< RMS of each rotation-vector component while moving [deg]; 0 = rigid (off)
  double centre_hz = 10.0;            ///< centre of the wobble's frequency band [Hz]
  double relative_bandwidth = 0.3;    ///< frequencies drawn in centre_hz * [1 - this, 1 + this] [1], in [0, 0.9]
};

/// Sines per axis of the soft-tissue wobble.
constexpr std::size_t kSoftTissueTerms = 4;

struct SimParams {
  uint64_t seed = 1;                 ///< every random draw derives from it
  double duration_s = 40.0;          ///< recording length [s]
  double rate_hz = 100.0;            ///< sample rate of next() [Hz]
  double rest_s = 3.0;               ///< still zero pose at the start [s]
  ArmSide side = ArmSide::right;     ///< selects the pronation truth sign and the shoulder side
  ImuNoiseParams noise;              ///< error model, the same for both IMUs (independent draws)
  bool mag_enabled = true;           ///< false: samples carry no magnetometer data (6D)
  Vec3 earth_field_uT = Vec3(0.0, 20.0, -45.0);  ///< earth field in ENU [uT] (mid-latitude, dip ~66 deg)
  std::array<MagDisturbance, kMaxMagDisturbances> mag_disturbances{};
  std::size_t mag_disturbance_count = 0;  ///< used entries of mag_disturbances
  MotionParams motion;
  ArmGeometry geometry;
  SoftTissueParams soft_tissue;      ///< wobbling mounts; default off (rigid)
};

/// Empty when the parameters are usable, else a one-line reason naming the field.
std::string validate(const SimParams& params);

/// Noise-free physical truth of one sensor.
struct SensorTruth {
  Quat orientation = Quat::Identity();  ///< sensor -> ENU
  Vec3 gyr_rad_s = Vec3::Zero();        ///< angular rate in the sensor frame [rad/s]
  Vec3 acc_m_s2 = Vec3::Zero();         ///< specific force R^T (a + g z) in the sensor frame [m/s^2]
  Vec3 mag_uT = Vec3::Zero();           ///< magnetic field in the sensor frame incl. disturbance [uT]
  Vec3 position_m = Vec3::Zero();       ///< sensor position in ENU [m]
  Vec3 wobble_rad = Vec3::Zero();       ///< soft-tissue rotation vector theta, R(seg<-S) = M exp([theta]x), S [rad]
  double mag_disturbance_deg = 0.0;     ///< current rotation of the field at this sensor [deg]
};

struct PhysicalState {
  double t_s = 0.0;
  SensorTruth upper;                 ///< IMU1
  SensorTruth fore;                  ///< IMU2
  double flexion_true_deg = 0.0;     ///< flexion from the zero pose [deg]
  double pronation_true_deg = 0.0;   ///< anatomical pronation from the zero pose for the side [deg]
  double flexion_joint_deg = 0.0;    ///< raw joint coordinate theta_f (0 = forearm along the humerus) [deg]
  double pronation_joint_deg = 0.0;  ///< raw joint coordinate theta_p, right-handed about b [deg]
  bool resting = false;              ///< inside the initial rest (zero pose)
  bool still = false;                ///< nothing moves: the initial rest or the middle of a still phase
};

struct SimSample {
  PairedSample imu;     ///< noisy samples as recorded
  PhysicalState truth;  ///< noise-free truth at imu.t_s
};

/// Constants drawn from the seed at construction: mounting, axes, zero pose and trajectories.
struct ArmModel {
  Quat mounting_upper = Quat::Identity();  ///< IMU1 sensor -> upper-arm segment frame U
  Quat mounting_fore = Quat::Identity();   ///< IMU2 sensor -> forearm segment frame F
  Vec3 flexion_axis_segment = Vec3::UnitZ();    ///< a in U (unit)
  Vec3 pronation_axis_segment = Vec3::UnitY();  ///< b in F (unit, proximal)
  Vec3 imu1_position_segment_m = Vec3::Zero();  ///< IMU1 in U, origin at the shoulder [m]
  Vec3 imu2_position_segment_m = Vec3::Zero();  ///< IMU2 in F, origin at the elbow [m]
  double flexion_zero_rad = 0.0;           ///< theta_f during the rest [rad]
  double pronation_zero_rad = 0.0;         ///< theta_p during the rest [rad]
  std::array<double, 3> shoulder_zero_rad{};  ///< shoulder flexion, abduction, rotation at rest [rad]
  double heading_zero_rad = 0.0;           ///< body heading at rest, from north towards west [rad]
  Vec3 trunk_centre_m = Vec3(0.0, 0.0, 1.0);  ///< trunk axis reference point at rest, ENU [m]
  double flexion_mean_rad = 0.0;           ///< flexion offset mean; oscillation is `flexion` below
  MultiSine flexion;                       ///< theta_f - zero - mean [rad]
  MultiSine pronation;                     ///< theta_p - zero [rad]
  std::array<MultiSine, 3> shoulder;       ///< shoulder angles minus zero [rad]
  MultiSine heading;                       ///< heading minus zero [rad]
  std::array<MultiSine, 3> trunk_sway;     ///< trunk reference point offset, ENU [m]
  std::array<MultiSine, 3> wobble_upper;   ///< IMU1 soft-tissue rotation vector before gating, S1 [rad]
  std::array<MultiSine, 3> wobble_fore;    ///< IMU2 soft-tissue rotation vector before gating, S2 [rad]
};

class ArmSimulator {
 public:
  explicit ArmSimulator(const SimParams& params);

  /// False when validate(params) failed; next() then returns false at once.
  bool valid() const { return valid_; }

  /// Noise-free truth at any finite time t_s (also before 0 and after duration_s). Allocation-free,
  /// const and thread-compatible (several threads may call it on one simulator). A non-finite t_s
  /// gives non-finite values: callers pass clock times, never a NaN.
  PhysicalState physical_at(double t_s) const;

  /// The next noisy sample at t = k / rate_hz, k = 0, 1, ...; false after the last sample.
  bool next(SimSample& out);

  /// Samples next() produces in all: floor(duration_s * rate_hz).
  std::size_t sample_count() const { return sample_count_; }

  /// True flexion axis a in IMU1's frame: unit, right-handed for positive flexion.
  Vec3 flexion_axis_imu1() const;
  /// True pronation axis b in IMU2's frame: unit, pointing proximally.
  Vec3 pronation_axis_imu2() const;

  const ArmModel& model() const { return model_; }
  const SimParams& params() const { return params_; }
  const ImuNoise& noise_upper() const { return noise_upper_; }
  const ImuNoise& noise_fore() const { return noise_fore_; }

 private:
  struct Pose;
  Pose pose_at(double t_s) const;
  Vec3 field_at(Sensor sensor, double t_s, double& angle_deg) const;

  SimParams params_;
  bool valid_ = false;
  ArmModel model_;
  ImuNoise noise_upper_;
  ImuNoise noise_fore_;
  std::size_t sample_count_ = 0;
  std::size_t next_index_ = 0;
};

}  // namespace elbowcal::sim
