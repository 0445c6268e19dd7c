// The BROAD metric, trial reader, decimation and a regression run on one real trial.
#include <gtest/gtest.h>

#if __has_include("elbowcal/broad/trial.hpp") && (__has_include(<hdf5.h>) || __has_include(<hdf5/serial/hdf5.h>))
#define ELBOWCAL_HAVE_BROAD 1
#else
#define ELBOWCAL_HAVE_BROAD 0
#endif

#if ELBOWCAL_HAVE_BROAD

#if __has_include(<hdf5.h>)
#include <hdf5.h>
#else
#include <hdf5/serial/hdf5.h>
#endif

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <random>
#include <regex>
#include <sstream>
#include <string>

#include "elbowcal/broad/metric.hpp"
#include "test_emulator.hpp"
#include "elbowcal/broad/run.hpp"
#include "elbowcal/broad/trial.hpp"

namespace elbowcal::broad {
namespace {

Quat axis_angle_deg(const Vec3& axis, double deg) { return Quat(Eigen::AngleAxisd(deg * kRadPerDeg, axis.normalized())); }

Quat random_unit(std::mt19937& rng) {
  std::normal_distribution<double> n(0.0, 1.0);
  Quat q(n(rng), n(rng), n(rng), n(rng));
  return q.normalized();
}

TEST(BroadMetric, PureHeadingError) {
  std::mt19937 rng(1);
  for (double deg : {0.5, 3.0, 45.0, 170.0}) {
    const Quat ref = random_unit(rng);
    const Quat est = axis_angle_deg(Vec3::UnitZ(), deg) * ref;  // error in the earth frame
    const ErrorAnglesDeg e = error_angles_deg(est, ref);
    EXPECT_NEAR(e.total_deg, deg, 1e-6);
    EXPECT_NEAR(e.heading_deg, deg, 1e-6);
    EXPECT_NEAR(e.inclination_deg, 0.0, 1e-5);
  }
}

TEST(BroadMetric, PureInclinationError) {
  std::mt19937 rng(2);
  for (double deg : {0.5, 3.0, 45.0, 120.0}) {
    for (const Vec3& axis : {Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(1, -2, 0)}) {
      const Quat ref = random_unit(rng);
      const Quat est = axis_angle_deg(axis, deg) * ref;
      const ErrorAnglesDeg e = error_angles_deg(est, ref);
      EXPECT_NEAR(e.total_deg, deg, 1e-6);
      EXPECT_NEAR(e.heading_deg, 0.0, 1e-6);
      EXPECT_NEAR(e.inclination_deg, deg, 1e-6);
    }
  }
}

TEST(BroadMetric, HeadingThenTiltSeparates) {
  // q_err = q_z(alpha) q_x(beta): w^2 + z^2 = cos^2(beta/2), z/w = tan(alpha/2).
  std::mt19937 rng(3);
  for (int i = 0; i < 50; ++i) {
    std::uniform_real_distribution<double> u(0.0, 80.0);
    const double alpha = u(rng), beta = u(rng);
    const Quat ref = random_unit(rng);
    const Quat est = axis_angle_deg(Vec3::UnitZ(), alpha) * axis_angle_deg(Vec3::UnitX(), beta) * ref;
    const ErrorAnglesDeg e = error_angles_deg(est, ref);
    EXPECT_NEAR(e.heading_deg, alpha, 1e-6);
    EXPECT_NEAR(e.inclination_deg, beta, 1e-6);
    const double total = 2.0 * std::acos(std::cos(alpha / 2 * kRadPerDeg) * std::cos(beta / 2 * kRadPerDeg)) * kDegPerRad;
    EXPECT_NEAR(e.total_deg, total, 1e-6);
  }
}

TEST(BroadMetric, SignOfQuaternionDoesNotMatter) {
  const Quat ref = axis_angle_deg(Vec3(1, 2, 3), 40.0);
  const Quat est = axis_angle_deg(Vec3(0, 1, 0), 7.0) * ref;
  const Quat neg(-est.w(), -est.x(), -est.y(), -est.z());
  const ErrorAnglesDeg a = error_angles_deg(est, ref), b = error_angles_deg(neg, ref);
  EXPECT_NEAR(a.total_deg, b.total_deg, 1e-9);
  EXPECT_NEAR(a.heading_deg, b.heading_deg, 1e-9);
  EXPECT_NEAR(a.inclination_deg, b.inclination_deg, 1e-9);
}

Trial constant_trial(std::size_t n) {
  Trial t;
  t.name = "synthetic";
  t.sampling_rate_hz = 100.0;
  t.gyr_rad_s.assign(n, Vec3::Zero());
  t.acc_m_s2.assign(n, Vec3(0, 0, kGravity_m_s2));
  t.mag_uT.assign(n, Vec3(0, 20, -40));
  t.opt_quat.assign(n, Quat::Identity());
  t.movement.assign(n, 1);
  return t;
}

TEST(BroadMetric, RmseOverMovementAndFiniteReferenceOnly) {
  Trial t = constant_trial(6);
  std::vector<Quat> est(6, Quat::Identity());
  // Counted: samples 0 (3 deg heading), 1 (4 deg tilt), 2 (0). Not counted: 3 (no movement),
  // 4 (NaN reference), 5 (no movement).
  est[0] = axis_angle_deg(Vec3::UnitZ(), 3.0);
  est[1] = axis_angle_deg(Vec3::UnitX(), 4.0);
  est[3] = axis_angle_deg(Vec3::UnitX(), 50.0);
  est[4] = axis_angle_deg(Vec3::UnitX(), 50.0);
  est[5] = axis_angle_deg(Vec3::UnitZ(), 50.0);
  t.movement[3] = 0;
  t.movement[5] = 0;
  t.opt_quat[4] = Quat(NAN, NAN, NAN, NAN);
  const TrialRmse r = rmse(est, t);
  EXPECT_EQ(r.samples, 3u);
  EXPECT_NEAR(r.total_deg, std::sqrt((9.0 + 16.0) / 3.0), 1e-6);
  EXPECT_NEAR(r.heading_deg, std::sqrt(9.0 / 3.0), 1e-6);
  EXPECT_NEAR(r.inclination_deg, std::sqrt(16.0 / 3.0), 1e-6);
}

TEST(BroadTrial, DecimateIsBlockMean) {
  Trial t = constant_trial(10);  // 3 full blocks, 1 sample dropped
  for (std::size_t i = 0; i < t.size(); ++i) {
    t.gyr_rad_s[i] = Vec3(double(i), 0, 0);
    t.opt_quat[i] = axis_angle_deg(Vec3::UnitZ(), double(i));
  }
  t.movement[4] = 0;
  t.opt_quat[7] = Quat(NAN, NAN, NAN, NAN);
  const Trial d = decimate(t, 3, BlockReference::mean);
  ASSERT_EQ(d.size(), 3u);
  EXPECT_NEAR(d.sampling_rate_hz, 100.0 / 3.0, 1e-12);
  EXPECT_NEAR(d.gyr_rad_s[0].x(), 1.0, 1e-12);
  EXPECT_NEAR(d.gyr_rad_s[2].x(), 7.0, 1e-12);
  EXPECT_NEAR(error_angles_deg(d.opt_quat[0], axis_angle_deg(Vec3::UnitZ(), 1.0)).total_deg, 0.0, 1e-3);
  EXPECT_EQ(d.movement[0], 1);
  EXPECT_EQ(d.movement[1], 0) << "a block counts only if all its samples move";
  EXPECT_FALSE(d.opt_quat[2].coeffs().allFinite()) << "a lost marker poisons its block";
  const Trial last = decimate(t, 3, BlockReference::last);
  EXPECT_NEAR(error_angles_deg(last.opt_quat[0], axis_angle_deg(Vec3::UnitZ(), 2.0)).total_deg, 0.0, 1e-6);
}

// --- Reader: bad files give errors naming the file and the dataset.

struct H5Writer {
  hid_t file;
  explicit H5Writer(const std::string& path) { file = H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT); }
  ~H5Writer() { H5Fclose(file); }
  void matrix(const char* name, hsize_t rows, hsize_t cols) {
    const hsize_t dims[2] = {rows, cols};
    const hid_t space = H5Screate_simple(cols == 0 ? 1 : 2, dims, nullptr);
    const hid_t ds = H5Dcreate2(file, name, H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT, H5P_DEFAULT);
    std::vector<double> data(rows * (cols == 0 ? 1 : cols), 0.5);
    H5Dwrite(ds, H5T_NATIVE_DOUBLE, H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data());
    H5Dclose(ds);
    H5Sclose(space);
  }
  void rate(double hz) {
    const hid_t space = H5Screate(H5S_SCALAR);
    const hid_t attr = H5Acreate2(file, "sampling_rate", H5T_IEEE_F64LE, space, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(attr, H5T_NATIVE_DOUBLE, &hz);
    H5Aclose(attr);
    H5Sclose(space);
  }
};

std::string temp_path(const std::string& name) { return (std::filesystem::path(testing::TempDir()) / name).string(); }

void write_trial(const std::string& path, hsize_t gyr_cols, bool with_movement, hsize_t quat_rows = 20) {
  H5Writer w(path);
  w.rate(285.714);
  w.matrix("imu_gyr", 20, gyr_cols);
  w.matrix("imu_acc", 20, 3);
  w.matrix("imu_mag", 20, 3);
  w.matrix("opt_quat", quat_rows, 4);
  if (with_movement) w.matrix("movement", 20, 0);
}

TEST(BroadTrial, ReadsAWellFormedFile) {
  const std::string path = temp_path("good_trial.hdf5");
  write_trial(path, 3, true);
  Trial t;
  std::string error;
  ASSERT_TRUE(read_trial(path, t, error)) << error;
  EXPECT_EQ(t.size(), 20u);
  EXPECT_EQ(t.name, "good_trial");
  EXPECT_NEAR(t.sampling_rate_hz, 285.714, 1e-9);
  EXPECT_EQ(t.movement[0], 1);
}

TEST(BroadTrial, WrongShapeNamesFileAndDataset) {
  const std::string path = temp_path("bad_shape.hdf5");
  write_trial(path, 2, true);
  Trial t;
  std::string error;
  EXPECT_FALSE(read_trial(path, t, error));
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_NE(error.find("imu_gyr"), std::string::npos) << error;
  EXPECT_NE(error.find("shape"), std::string::npos) << error;
}

TEST(BroadTrial, LengthMismatchNamesDataset) {
  const std::string path = temp_path("bad_length.hdf5");
  write_trial(path, 3, true, 19);
  Trial t;
  std::string error;
  EXPECT_FALSE(read_trial(path, t, error));
  EXPECT_NE(error.find("opt_quat"), std::string::npos) << error;
}

TEST(BroadTrial, MissingDatasetNamesFileAndDataset) {
  const std::string path = temp_path("no_movement.hdf5");
  write_trial(path, 3, false);
  Trial t;
  std::string error;
  EXPECT_FALSE(read_trial(path, t, error));
  EXPECT_NE(error.find(path), std::string::npos) << error;
  EXPECT_NE(error.find("'movement'"), std::string::npos) << error;
  EXPECT_NE(error.find("missing"), std::string::npos) << error;
}

TEST(BroadTrial, MissingOrNonHdf5File) {
  Trial t;
  std::string error;
  EXPECT_FALSE(read_trial(temp_path("does_not_exist.hdf5"), t, error));
  EXPECT_NE(error.find("does_not_exist.hdf5"), std::string::npos) << error;
  const std::string text = temp_path("text.hdf5");
  std::ofstream(text) << "not hdf5\n";
  EXPECT_FALSE(read_trial(text, t, error));
  EXPECT_NE(error.find("not an HDF5 file"), std::string::npos) << error;
}

TEST(BroadTool, BadInputExitsNonZeroWithMessage) {
  const std::string tool = std::string(ELBOWCAL_BINARY_DIR) + "/tools/elbow-broad";
  if (!std::filesystem::exists(tool)) GTEST_SKIP() << "elbow-broad not built at " << tool;
  const std::string path = temp_path("bad_shape_cli.hdf5");
  write_trial(path, 2, true);
  const std::string err = temp_path("cli_err.txt");
  const int rc = std::system((elbowcal::test::emulator_prefix() + tool + " " + path + " >/dev/null 2>" + err).c_str());
  EXPECT_NE(rc, 0);
  std::stringstream ss;
  ss << std::ifstream(err).rdbuf();
  EXPECT_NE(ss.str().find("imu_gyr"), std::string::npos) << ss.str();
  EXPECT_NE(ss.str().find(path), std::string::npos) << ss.str();
}

// --- Regression on one real trial against the committed results of `elbow-broad --rate 95 --json`.

struct Expected {
  double total_deg = NAN, heading_deg = NAN, inclination_deg = NAN;
};

std::map<std::string, Expected> load_results(const std::string& path) {
  std::map<std::string, Expected> out;
  std::ifstream in(path);
  std::string line;
  const std::regex trial_re("\"trial\": \"([^\"]+)\", \"mode\": \"(9d|6d)\"");
  auto number = [](const std::string& l, const std::string& key) -> double {
    const auto pos = l.find("\"" + key + "\": ");
    if (pos == std::string::npos) return NAN;
    const std::string rest = l.substr(pos + key.size() + 4);
    return rest.rfind("null", 0) == 0 ? NAN : std::strtod(rest.c_str(), nullptr);
  };
  while (std::getline(in, line)) {
    std::smatch m;
    if (!std::regex_search(line, m, trial_re)) continue;
    out[m[1].str() + "/" + m[2].str()] = {number(line, "total_deg"), number(line, "heading_deg"),
                                          number(line, "inclination_deg")};
  }
  return out;
}

class BroadRegression : public testing::Test {
 protected:
  void SetUp() override {
    const std::filesystem::path dir = std::filesystem::path(ELBOWCAL_SHARED_DATA_DIR) / "broad";
    file_ = (dir / (std::string(kTrial) + ".hdf5")).string();
    if (!std::filesystem::exists(file_)) {
      GTEST_SKIP() << "BROAD trial not found at " << file_ << " (shared data absent)";
    }
    std::string error;
    ASSERT_TRUE(read_trial(file_, trial_, error)) << error;
    trial_ = decimate(trial_, 3, BlockReference::mean);
    expected_ = load_results(std::string(ELBOWCAL_SOURCE_DIR) + "/host_tests/data/broad_results_95hz.json");
    ASSERT_TRUE(expected_.count(std::string(kTrial) + "/9d")) << "no committed result for " << kTrial;
  }
  static constexpr const char* kTrial = "14_undisturbed_slow_translation_with_breaks_B";
  std::string file_;
  Trial trial_;
  std::map<std::string, Expected> expected_;
};

// Catches any change of the double-precision filter's output on real data: 0.001 deg on RMS values
// around 0.4-0.8 deg is far below any intended-change effect and far above libm rounding noise.
TEST_F(BroadRegression, DoubleMatchesCommittedResults) {
  constexpr double kTolDeg = 0.001;
  const TrialRmse r9 = rmse(run_filter(trial_, {}, true, ScalarKind::float64), trial_);
  const TrialRmse r6 = rmse(run_filter(trial_, {}, false, ScalarKind::float64), trial_);
  const Expected& e9 = expected_.at(std::string(kTrial) + "/9d");
  const Expected& e6 = expected_.at(std::string(kTrial) + "/6d");
  EXPECT_NEAR(r9.total_deg, e9.total_deg, kTolDeg);
  EXPECT_NEAR(r9.heading_deg, e9.heading_deg, kTolDeg);
  EXPECT_NEAR(r9.inclination_deg, e9.inclination_deg, kTolDeg);
  EXPECT_NEAR(r6.inclination_deg, e6.inclination_deg, kTolDeg);
  EXPECT_GT(r9.samples, 5000u);
}

TEST_F(BroadRegression, FloatAndFixedAgreeWithDouble) {
  const TrialRmse d = rmse(run_filter(trial_, {}, true, ScalarKind::float64), trial_);
  for (ScalarKind k : {ScalarKind::float32, ScalarKind::fixed}) {
    const TrialRmse r = rmse(run_filter(trial_, {}, true, k), trial_);
    EXPECT_NEAR(r.total_deg, d.total_deg, 0.1) << to_string(k);
    EXPECT_NEAR(r.heading_deg, d.heading_deg, 0.1) << to_string(k);
    EXPECT_NEAR(r.inclination_deg, d.inclination_deg, 0.1) << to_string(k);
  }
}

}  // namespace
}  // namespace elbowcal::broad

#else  // !ELBOWCAL_HAVE_BROAD

TEST(Broad, Skipped) { GTEST_SKIP() << "elbowcal_broad is not built (needs tools/elbow_broad.cpp and HDF5)"; }

#endif
