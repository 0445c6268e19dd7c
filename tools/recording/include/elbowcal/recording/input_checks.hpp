// Plausibility checks of a recording that is valid CSV but may be wrong (issue 14): the units of t,
// the gyros and the accelerometers, gaps in time, values beyond any sensor's full scale, an
// accelerometer axis whose sign is flipped, and IMU1/IMU2 swapped. elbow-replay feeds every row and
// reports the findings as warnings (stderr and --summary-json) or, where the result would be
// meaningless, as an error. How each test works and how reliable it is: docs/replay.md, "Input checks".
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "elbowcal/recording/recording_reader.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::recording {

enum class GyroUnit : uint8_t { rad_s, deg_s };
enum class AccUnit : uint8_t { m_s2, g };
enum class TimeUnit : uint8_t { s, ms, us };

const char* to_string(GyroUnit u);
const char* to_string(AccUnit u);
const char* to_string(TimeUnit u);
/// Parses an option value ("rad/s", "deg/s"; "m/s2", "g"; "s", "ms", "us"). False if unknown.
bool parse_unit(const std::string& text, GyroUnit& out);
bool parse_unit(const std::string& text, AccUnit& out);
bool parse_unit(const std::string& text, TimeUnit& out);

/// The input's units (--gyro-unit, --acc-unit, --time-unit) and whether they were given.
struct InputUnits {
  GyroUnit gyro = GyroUnit::rad_s;
  AccUnit acc = AccUnit::m_s2;
  TimeUnit time = TimeUnit::s;
  bool gyro_given = false;
  bool acc_given = false;
  bool time_given = false;
};

/// Converts the row's t, gyro and accelerometer values to s, rad/s and m/s^2. The defaults leave
/// the row untouched (bit-identical replays).
void apply_units(const InputUnits& units, RecordingRow& row);

/// Full scale of the widest common MEMS ranges: beyond it a value is not a reading [rad/s, m/s^2].
constexpr double kGyroFullScale_rad_s = 4000.0 * kRadPerDeg;
constexpr double kStandardGravity_m_s2 = 9.80665;
constexpr double kAccFullScale_m_s2 = 32.0 * kStandardGravity_m_s2;
/// The first field of the sample beyond full scale ("gyr1_x", ...), or nullptr when all are within.
const char* beyond_full_scale(const PairedSample& sample);

/// A time difference above this is a gap: the tracker starts afresh after it [s].
constexpr double kGapMin_s = 0.5;
/// ... and above this many median sample periods (low-rate recordings).
constexpr double kGapMinPeriods = 10.0;
/// Sample periods above this are implausible for an IMU recording: the time unit is wrong [s].
constexpr double kMaxPlausiblePeriod_s = 0.2;

/// One finding: `check` is a stable key (JSON), `message` the sentence for the user.
struct InputWarning {
  std::string check;
  std::string message;
};

/// A gap in time: the row after it and the two times [s].
struct TimeGap {
  uint64_t line = 0;
  double t_before_s = 0.0;
  double t_after_s = 0.0;
};

/// The gyro/accelerometer agreement of one IMU: the change of the gravity direction over short
/// blocks of samples, measured by the accelerometer and predicted by the gyro (dg/dt = -w x g).
struct GravityAgreement {
  static constexpr int kHypotheses = 4;  ///< as read; acc x, y or z negated
  uint64_t blocks = 0;                   ///< blocks with a clear tilt change
  std::array<double, kHypotheses> dot{};       ///< sum of predicted . measured
  std::array<double, kHypotheses> predicted2{};///< sum of |predicted|^2
  double measured2 = 0.0;                      ///< sum of |measured|^2
  /// Cosine between prediction and measurement (1: consistent) for hypothesis h.
  double agreement(int h) const;
  /// |predicted| / |measured| in the least-squares sense: 1 when the gyro is in rad/s, 57 in deg/s.
  double gain(int h) const;
  int best() const;  ///< the hypothesis with the highest agreement
};

/// What the replay gives the IMU-order test at the end of the run.
struct ImuOrderInput {
  bool zero_pose_taken = false;
  bool axes_valid = false;
  bool axes_converged = false;         ///< the estimator converged (unconverged axes say nothing)
  Vec3 acc_dir_upper = Vec3::UnitZ();  ///< zero pose: up in IMU1's frame
  Vec3 acc_dir_fore = Vec3::UnitZ();   ///< zero pose: up in IMU2's frame
  Vec3 flexion_axis_upper = Vec3::UnitX();
  Vec3 pronation_axis_fore = Vec3::UnitX();
};

/// The IMU-order test: score = |b . up2| - |a . up1| at the zero pose. The pronation axis b lies
/// along the forearm, vertical when the arm hangs; the flexion axis a is horizontal. With the IMUs
/// swapped the estimator finds the pronation axis in IMU1 and the flexion axis in IMU2: the score
/// turns negative.
struct ImuOrder {
  bool tested = false;
  double score = 0.0;       ///< -1 (swapped) .. +1 (as labelled)
  const char* verdict = "untested";  ///< "as_labelled", "swapped", "unclear", "untested"
};
ImuOrder imu_order(const ImuOrderInput& in);
/// |score| below this is "unclear" (the zero pose was not with the arm hanging).
constexpr double kImuOrderMinScore = 0.4;

class InputChecks {
 public:
  explicit InputChecks(const InputUnits& units) : units_(units) {}

  /// Before the tracker starts, on the read-ahead rows (units applied) and their median period:
  /// the time unit and the accelerometer unit. Returns an error message (the result would be
  /// meaningless) or an empty string; warnings go to warnings().
  std::string check_probe(const std::vector<RecordingRow>& rows, double median_period_s,
                          std::size_t differences, const std::string& name);

  /// Every row, units applied, in order. Returns true when the row follows a gap (the tracker must
  /// start afresh before it). Marks a row beyond full scale as not finite (a bad sample).
  bool add_row(RecordingRow& row);
  /// The recording is elbowd's raw log: its tracker went on across gaps (a stalled stream), so the
  /// replay must too to reproduce it; the gap warning says so instead of "started afresh".
  void set_device_log(bool device_log) { device_log_ = device_log; }

  /// After the last row: the end-of-run checks. Returns an error message or an empty string.
  std::string finish(const ImuOrderInput& order, const std::string& name);

  const std::vector<InputWarning>& warnings() const { return warnings_; }
  const std::vector<TimeGap>& gaps() const { return gaps_; }  ///< the first kMaxListedGaps
  uint64_t gap_count() const { return gap_count_; }
  uint64_t beyond_full_scale_rows() const { return beyond_rows_; }
  uint64_t first_beyond_full_scale_line() const { return first_beyond_line_; }
  /// Block lengths of the gravity agreement (0.05, 0.1 and 0.25 s).
  static constexpr int kScales = 3;
  const GravityAgreement& agreement(int imu, int scale = 0) const { return agreement_[index(scale, imu)]; }
  const ImuOrder& order() const { return order_; }
  const InputUnits& units() const { return units_; }
  double acc_median_m_s2(int imu) const;  ///< median |acc| over the run (NaN without rows)
  double gyro_p99_rad_s(int imu) const;   ///< 99th percentile |gyro| as read (NaN under 100 rows)
  static constexpr std::size_t kMaxListedGaps = 20;

  /// The findings as one JSON object (the summary's "input_checks").
  std::string json() const;

 private:
  struct Block {  ///< one IMU's current block
    bool active = false;
    double duration_s = 0.0;
    bool start_quiet = false;  ///< |acc| near the reference at the block's start
    bool quiet = true;         ///< ... and at every sample since
    Vec3 start_dir = Vec3::UnitZ();
    Vec3 last_dir = Vec3::UnitZ();
    // Explicitly zero: Eigen vectors are not zeroed by value-initialization (predicted{} left garbage).
    std::array<Vec3, GravityAgreement::kHypotheses> predicted{Vec3::Zero(), Vec3::Zero(), Vec3::Zero(), Vec3::Zero()};
  };
  void note_gap(const RecordingRow& row);
  static std::size_t index(int scale, int imu) { return static_cast<std::size_t>(scale * 2 + imu); }
  void add_agreement(int imu, const Vec3& gyr, const Vec3& acc, double dt, bool usable);
  void add_agreement_at(int scale, int imu, const Vec3& gyr, const Vec3& acc, double dt, bool usable);
  void close_block(int scale, int imu);
  void check_flip(int imu);
  void warn(const char* check, std::string message);
  std::string check_agreement(int imu, const std::string& name);
  std::string check_gyro_rates(int imu, const std::string& name);
  void check_acc_scale(int imu);

  InputUnits units_;
  std::vector<InputWarning> warnings_;
  std::vector<TimeGap> gaps_;
  uint64_t gap_count_ = 0;
  bool device_log_ = false;
  uint64_t beyond_rows_ = 0;
  uint64_t first_beyond_line_ = 0;
  const char* first_beyond_field_ = nullptr;
  double median_period_s_ = 0.01;
  std::array<double, 2> acc_reference_m_s2_{};  ///< probe median |acc| per IMU (0: none)
  bool have_t_ = false;
  double last_t_s_ = 0.0;
  std::array<GravityAgreement, 2 * kScales> agreement_{};  ///< [scale * 2 + imu]
  std::array<Block, 2 * kScales> block_{};
  std::array<std::vector<uint32_t>, 2> acc_histogram_{};   ///< |acc| in 0.05 m/s^2 bins
  std::array<std::vector<uint32_t>, 2> gyro_histogram_{};  ///< |gyro| in 0.25 rad/s bins (to 200)
  ImuOrder order_;
};

}  // namespace elbowcal::recording
