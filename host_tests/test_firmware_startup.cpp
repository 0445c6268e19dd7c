// elbowd's acquisition through start-up and re-initialisation (issues 17 and 14), single-threaded on
// the simulated board with a manual clock: the chips answer after their boot time, a re-init never
// holds a step() call, and an LSM6DSO32 configured as an LSM6DSO is flagged for the control thread.
#include <gtest/gtest.h>

#include <algorithm>
#include <memory>
#include <string>

#include "elbowcal/drivers/models/lsm6dso_model.hpp"
#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/daemon.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::firmware;

struct Rig {
  explicit Rig(const SimulationOptions& options) {
    SimulationOptions so = options;
    so.manual_clock = true;
    std::string error;
    ok = open_simulated_board(config, so, board, error);
    EXPECT_TRUE(ok) << error;
    power_up_ns = board.clock->now_ns();
    acquisition = std::make_unique<Acquisition>(board.upper, board.fore, *board.clock, *acq, status);
    ok = ok && acquisition->start_chips(error);
    EXPECT_TRUE(ok) << error;
  }
  /// step() for duration_ns; returns the most clock time one step() spent outside its wait (the
  /// manual clock moves only in sleeps: the wait for an edge, or a driver sleeping).
  int64_t run(int64_t duration_ns) {
    int64_t worst = 0;
    const int64_t end = board.clock->now_ns() + duration_ns;
    while (board.clock->now_ns() < end) {
      acquisition->step(10'000'000);
      AcqRecord r;
      while (acq->pop(r)) {
      }
      // The drivers' service() runs after the wait; measure it alone.
      const int64_t t0 = board.clock->now_ns();
      board.upper.imu->service();
      board.fore.imu->service();
      worst = std::max(worst, board.clock->now_ns() - t0);
    }
    return worst;
  }
  Config config;
  Board board;
  bool ok = false;
  int64_t power_up_ns = 0;
  SharedStatus status;
  std::unique_ptr<AcqRing> acq = std::make_unique<AcqRing>();
  std::unique_ptr<Acquisition> acquisition;
};

}  // namespace

TEST(FirmwareStartup, ChipsStartAfterTheirBootTimeWithoutProbeRetries) {
  SimulationOptions so;
  so.imu_boot_ns = drivers::models::kLsm6dsoPowerOnBootNs;
  Rig rig(so);
  ASSERT_TRUE(rig.ok);
  EXPECT_GE(rig.board.clock->now_ns() - rig.power_up_ns, drivers::models::kLsm6dsoPowerOnBootNs);
  EXPECT_EQ(rig.board.upper.imu->counters().probe_retries, 0u);
  EXPECT_EQ(rig.board.fore.imu->counters().probe_retries, 0u);
  rig.run(500'000'000);
  EXPECT_GT(rig.status.samples_upper.load(), 40u);
  EXPECT_GT(rig.status.samples_fore.load(), 40u);
}

TEST(FirmwareStartup, ReinitOfOneImuNeverHoldsTheAcquisitionLoop) {
  Rig rig(SimulationOptions{});
  ASSERT_TRUE(rig.ok);
  rig.run(300'000'000);
  rig.board.sim_imu_model[0]->fail_next_transfers(3, hal::BusStatus::nack);
  rig.board.sim_imu_model[1]->self_reset();
  const uint64_t fore_before = rig.status.samples_fore.load();
  EXPECT_EQ(rig.run(2'000'000'000), 0);  // no clock time inside the drivers: they never sleep
  EXPECT_GE(rig.board.upper.imu->counters().reinits, 1u);
  EXPECT_EQ(rig.board.upper.imu->state(), drivers::DriverState::read);
  EXPECT_EQ(rig.board.fore.imu->state(), drivers::DriverState::read);
  EXPECT_GT(rig.status.samples_fore.load() - fore_before, 120u);
}

TEST(FirmwareStartup, Dso32ConfiguredAsDsoIsFlaggedForTheControlThread) {
  SimulationOptions so;
  so.imu_chip_variant = "LSM6DSO32";  // the board carries DSO32s; the config says LSM6DSO
  Rig rig(so);
  ASSERT_TRUE(rig.ok);
  rig.run(2'000'000'000);  // the simulated wearer rests at the start
  EXPECT_NEAR(rig.status.scale_mismatch_permille[0].load() * 1e-3, 0.5, 0.05);
  EXPECT_NEAR(rig.status.scale_mismatch_permille[1].load() * 1e-3, 0.5, 0.05);

  Rig right(SimulationOptions{});
  ASSERT_TRUE(right.ok);
  right.run(2'000'000'000);
  EXPECT_EQ(right.status.scale_mismatch_permille[0].load(), 0);
  EXPECT_EQ(right.status.scale_mismatch_permille[1].load(), 0);
  EXPECT_EQ(right.board.upper.imu->scale_check().state, drivers::ScaleCheck::State::ok);
}
