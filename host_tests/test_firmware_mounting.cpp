// Mount matrices (issue 17): the config keys and their validation, the simulated board's rotated
// magnetometer, the daemon applying the matrices, and elbowd --check-mounting finding a wrong one.
#include <gtest/gtest.h>

#include <cstdio>
#include <string>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/config.hpp"
#include "elbowcal/firmware/daemon.hpp"
#include "elbowcal/firmware/mount.hpp"
#include "elbowcal/firmware/mount_check.hpp"
#include "elbowcal/sim/arm_simulator.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::firmware;

std::string all_errors(const ConfigResult& r) {
  std::string s;
  for (const auto& e : r.errors) s += e.to_string() + "\n";
  return s;
}

Mat3 axes(const char* text) {
  Mat3 m = Mat3::Identity();
  EXPECT_EQ(parse_axes(text, m), "") << text;
  return m;
}

Config nine_d(const Mat3& mag_mount) {
  Config c;
  c.upper.mag_enabled = c.fore.mag_enabled = true;
  c.upper.mag_mount = c.fore.mag_mount = mag_mount;
  return c;
}

}  // namespace

TEST(FirmwareMounting, KeysParseAsSignedAxesOrRows) {
  const ConfigResult r = parse_config(
      "[imu.upper]\nmag_mount = \"y,-x,z\"\nimu_mount = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]\n"
      "[imu.fore]\nvariant = \"LSM6DSO32\"\nmag_mount = [[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]\n",
      "t.toml");
  ASSERT_TRUE(r.ok()) << all_errors(r);
  Mat3 expected;
  expected << 0, 1, 0, -1, 0, 0, 0, 0, 1;
  EXPECT_EQ(r.config.upper.mag_mount, expected);
  EXPECT_EQ(r.config.fore.mag_mount, expected);
  Mat3 imu;
  imu << 1, 0, 0, 0, 0, 1, 0, -1, 0;
  EXPECT_EQ(r.config.upper.imu_mount, imu);
  EXPECT_EQ(r.config.fore.imu_mount, Mat3::Identity());
  EXPECT_EQ(r.config.fore.variant, "LSM6DSO32");
  EXPECT_EQ(format_mount(expected), "y,-x,z");
}

TEST(FirmwareMounting, ReflectionsAndNonRotationsAreErrorsAtTheirKeyAndLine) {
  struct Case {
    const char* text;
    const char* message;
  } cases[] = {
      {"[imu.upper]\n\nmag_mount = \"x,y,-z\"\n",
       "t.toml:3:13: 'imu.upper.mag_mount' is a reflection (determinant -1), not a rotation: flip the sign of one row "
       "(one axis)"},
      {"[imu.fore]\nimu_mount = [[1, 0, 0], [0, 1, 0], [0, 0, 2]]\n",
       "t.toml:2:13: 'imu.fore.imu_mount' is not orthonormal (rows must be unit length and at right angles; M*M^T "
       "differs from I by 3)"},
      {"[imu.upper]\nmag_mount = \"x,x,z\"\n", "t.toml:2:13: 'imu.upper.mag_mount' is not orthonormal"},
      {"[imu.upper]\nmag_mount = \"x,y\"\n",
       "t.toml:2:13: 'imu.upper.mag_mount' = \"x,y\" must be three signed axes such as \"x,y,z\" or \"y,-x,z\""},
      {"[imu.upper]\nmag_mount = [[1, 0], [0, 1], [0, 0]]\n",
       "t.toml:2:13: 'imu.upper.mag_mount' row 1 must be an array of 3 numbers"},
      {"[imu.upper]\nmag_mount = 1\n", "t.toml:2:13: 'imu.upper.mag_mount' must be signed axes"},
      {"[imu.upper]\nvariant = \"LSM6DS3\"\n",
       "t.toml:2:11: 'imu.upper.variant' = \"LSM6DS3\": must be \"LSM6DSO\", \"LSM6DSOX\" or \"LSM6DSO32\""},
  };
  for (const Case& c : cases) {
    const ConfigResult r = parse_config(c.text, "t.toml");
    ASSERT_EQ(r.errors.size(), 1u) << c.text << all_errors(r);
    EXPECT_EQ(r.errors[0].to_string().rfind(c.message, 0), 0u) << r.errors[0].to_string();
  }
}

TEST(FirmwareMounting, TheDaemonTurnsARotatedMagnetometerIntoImuAxes) {
  // The simulated LIS3MDLs sit rotated by 90 deg about z; with the matching mag_mount the field
  // reaches the pairing in the IMU's axes (the simulator's truth), without it it does not.
  const Mat3 rotated = axes("y,-x,z");
  for (const bool matching : {true, false}) {
    const Config cfg = nine_d(matching ? rotated : Mat3::Identity());
    SimulationOptions so;
    so.manual_clock = true;
    so.mag_chip_mount = rotated;
    Board board;
    std::string error;
    ASSERT_TRUE(open_simulated_board(cfg, so, board, error)) << error;
    SharedStatus status;
    auto acq = std::make_unique<AcqRing>();
    Acquisition acquisition(board.upper, board.fore, *board.clock, *acq, status);
    ASSERT_TRUE(acquisition.start_chips(error)) << error;
    const int64_t end = board.first_tick_ns + 2'000'000'000;
    double error_uT = 0.0;
    int n = 0;
    while (board.clock->now_ns() < end) {
      acquisition.step(10'000'000);
      AcqRecord rec;
      while (acq->pop(rec)) {
        const double t_s = static_cast<double>(rec.sample.t_ns) * 1e-9 - board.sim_origin_s;
        const sim::PhysicalState truth = board.sim_arm->physical_at(t_s);
        const Vec3& mag = rec.imu == 0 ? truth.upper.mag_uT : truth.fore.mag_uT;
        error_uT += (rec.sample.imu.mag - mag).norm();
        ++n;
      }
    }
    ASSERT_GT(n, 100);
    if (matching) EXPECT_LT(error_uT / n, 3.0) << "mean |mag - truth| [uT]";
    else EXPECT_GT(error_uT / n, 10.0) << "mean |mag - truth| [uT]";
  }
}

TEST(FirmwareMounting, CheckMountingFindsARotatedMagnetometerAndSuggestsItsAxes) {
  const Mat3 rotated = axes("y,-x,z");
  for (const bool matching : {false, true}) {
    const Config cfg = nine_d(matching ? rotated : Mat3::Identity());
    SimulationOptions so;
    so.manual_clock = true;
    so.mag_chip_mount = rotated;
    Board board;
    std::string error;
    ASSERT_TRUE(open_simulated_board(cfg, so, board, error)) << error;
    std::FILE* out = std::tmpfile();
    ASSERT_NE(out, nullptr);
    MountCheckResult results[2];
    const int code = run_mount_check(board, 40.0, out, results);
    std::rewind(out);
    std::string text;
    char buf[512];
    while (std::fgets(buf, sizeof buf, out)) text += buf;
    std::fclose(out);
    // The forearm turns in every direction in the simulator's motion; it must be decided.
    const MountCheckResult& fore = results[1];
    ASSERT_TRUE(fore.mag.enough) << text;
    EXPECT_TRUE(results[0].accel.agrees) << text;
    EXPECT_TRUE(fore.accel.agrees) << text;
    if (matching) {
      EXPECT_TRUE(fore.mag.agrees) << text;
      EXPECT_EQ(code, 0) << text;
      EXPECT_EQ(text.find("DISAGREES"), std::string::npos) << text;
    } else {
      EXPECT_EQ(code, 1) << text;
      EXPECT_FALSE(fore.mag.agrees) << text;
      EXPECT_EQ(fore.best_mag_mount, rotated) << text;
      EXPECT_NE(text.find("fore: best signed axes \"y,-x,z\""), std::string::npos) << text;
      EXPECT_NE(text.find("set imu.fore.mag_mount = \"y,-x,z\""), std::string::npos) << text;
    }
  }
}
