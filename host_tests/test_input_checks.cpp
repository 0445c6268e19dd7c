// InputChecks on rows built in memory: the gravity agreement of a consistent recording is 1 whatever
// the stack held before (a block's predicted change must start at zero, not at what a temporary's
// uninitialised Eigen vectors happened to contain).
#include <gtest/gtest.h>

#include <cmath>
#include <vector>

#include "elbowcal/recording/input_checks.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::recording;

// Leaves large values on the stack below the caller's frame, where the next call's frames go.
__attribute__((noinline)) double dirty_stack() {
  volatile double junk[8192];
  for (int i = 0; i < 8192; ++i) junk[i] = 1.0e6 + i;
  return junk[8191];
}

/// Both IMUs turning about their x axis at `rate_rad_s`: gravity seen from the sensor turns by -w x g.
std::vector<RecordingRow> rotation_rows(double rate_rad_s, double duration_s, double rate_hz) {
  std::vector<RecordingRow> rows;
  const int n = static_cast<int>(duration_s * rate_hz);
  for (int i = 0; i < n; ++i) {
    RecordingRow row;
    row.line = static_cast<uint64_t>(i + 2);
    row.sample.t_s = i / rate_hz;
    const double angle = rate_rad_s * row.sample.t_s;
    const Vec3 gyr(rate_rad_s, 0.0, 0.0);
    const Vec3 acc(0.0, 9.81 * std::sin(angle), 9.81 * std::cos(angle));
    row.sample.upper.gyr_rad_s = gyr;
    row.sample.upper.acc_m_s2 = acc;
    row.sample.fore.gyr_rad_s = gyr;
    row.sample.fore.acc_m_s2 = acc;
    rows.push_back(row);
  }
  return rows;
}

TEST(InputChecks, GravityAgreementOfAConsistentRotationIsOneWhateverTheStackHeld) {
  InputChecks checks{InputUnits{}};
  for (RecordingRow row : rotation_rows(1.0, 20.0, 100.0)) {
    ASSERT_GT(dirty_stack(), 0.0);
    checks.add_row(row);
  }
  for (int imu = 0; imu < 2; ++imu) {
    for (int scale = 0; scale < InputChecks::kScales; ++scale) {
      const GravityAgreement& a = checks.agreement(imu, scale);
      ASSERT_GT(a.blocks, 10u) << "imu " << imu << " scale " << scale;
      EXPECT_GT(a.agreement(0), 0.999) << "imu " << imu << " scale " << scale;
      EXPECT_NEAR(a.gain(0), 1.0, 0.01) << "imu " << imu << " scale " << scale;
      EXPECT_EQ(a.best(), 0) << "imu " << imu << " scale " << scale;
    }
  }
  ImuOrderInput order;
  EXPECT_TRUE(checks.finish(order, "rows").empty());
  for (const InputWarning& w : checks.warnings()) ADD_FAILURE() << w.check << ": " << w.message;
}

}  // namespace
