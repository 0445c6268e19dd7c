// elbowd's data path on the simulated board, single-threaded on a manual clock: the chip models'
// drifting 104 Hz samples go through the real drivers, the acquisition ring, the pairing and the
// tracker; the paired samples must equal the simulator's truth at the tick's resampling instant
// (within the sensor error model), and injected faults must be flagged and recovered from.
#include <gtest/gtest.h>

#include <cmath>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/daemon.hpp"
#include "elbowcal/sim/arm_simulator.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::firmware;

struct Rig {
  Rig(uint64_t seed, bool mag, double max_drift_ppm = 2000.0) {
    config.upper.mag_enabled = mag;
    config.fore.mag_enabled = mag;
    SimulationOptions so;
    so.seed = seed;
    so.manual_clock = true;
    so.max_drift_ppm = max_drift_ppm;
    std::string error;
    ok = open_simulated_board(config, so, board, error);
    EXPECT_TRUE(ok) << error;
    acquisition = std::make_unique<Acquisition>(board.upper, board.fore, *board.clock, *acq, status);
    ok = ok && acquisition->start_chips(error);
    EXPECT_TRUE(ok) << error;
    TrackerParams tp;
    tp.sample_rate_hz = kTickRate_hz;
    tracker = std::make_unique<ElbowTracker>(tp);
    processor = std::make_unique<TickProcessor>(PairingParams{}, *tracker, *acq, *out, status);
  }
  int64_t tick_ns(uint64_t k) const { return board.first_tick_ns + static_cast<int64_t>(k) * kTickPeriodNs; }
  /// Acquisition up to tick k, then the tick. Returns whether a record came out.
  bool run_tick(uint64_t k, TickRecord& record) {
    const int64_t t = tick_ns(k);
    while (board.clock->now_ns() < t) acquisition->step(t - board.clock->now_ns());
    processor->on_timer(board.first_tick_ns, kTickPeriodNs, 1);
    bool got = false;
    while (out->pop(record)) got = true;
    return got;
  }
  Config config;
  Board board;
  bool ok = false;
  SharedStatus status;
  std::unique_ptr<AcqRing> acq = std::make_unique<AcqRing>();
  std::unique_ptr<OutRing> out = std::make_unique<OutRing>();
  std::unique_ptr<Acquisition> acquisition;
  std::unique_ptr<ElbowTracker> tracker;
  std::unique_ptr<TickProcessor> processor;
};

// Mean |paired - truth| over the motion, for the truth evaluated `shift_s` later than the sample's t.
struct Errors {
  double gyr = 0.0, acc = 0.0, mag = 0.0;
  int n = 0;
};

Errors compare_with_truth(Rig& rig, uint64_t ticks, double shift_s) {
  Errors e;
  for (uint64_t k = 0; k < ticks; ++k) {
    TickRecord r;
    if (!rig.run_tick(k, r)) continue;
    if (r.input.t_s < 4.0) continue;  // rest and motion start
    const sim::PhysicalState truth = rig.board.sim_arm->physical_at(r.input.t_s + shift_s);
    e.gyr += (r.input.upper.gyr_rad_s - truth.upper.gyr_rad_s).norm() + (r.input.fore.gyr_rad_s - truth.fore.gyr_rad_s).norm();
    e.acc += (r.input.upper.acc_m_s2 - truth.upper.acc_m_s2).norm() + (r.input.fore.acc_m_s2 - truth.fore.acc_m_s2).norm();
    if (r.input.upper.has_mag) e.mag += (r.input.upper.mag - truth.upper.mag_uT).norm();
    ++e.n;
  }
  e.gyr /= 2 * e.n;
  e.acc /= 2 * e.n;
  e.mag /= e.n;
  return e;
}

TEST(FirmwareDataPath, PairedSamplesMatchSimulatorTruthAtTheTickInstant) {
  for (uint64_t seed : {1u, 5u, 9u}) {
    Rig rig(seed, false);
    ASSERT_TRUE(rig.ok);
    const Errors e = compare_with_truth(rig, 1200, 0.0);
    ASSERT_GT(e.n, 700);
    // Error model: bias <= 0.5 deg/s per axis, noise 0.1 deg/s, LSB 70 mdps; acc noise 0.03 m/s^2.
    EXPECT_LT(e.gyr, 0.02) << "seed " << seed;
    EXPECT_LT(e.acc, 0.12) << "seed " << seed;
    EXPECT_EQ(rig.status.acq_dropped.load(), 0u);
    EXPECT_EQ(rig.processor->pairer().stats().held_late, 0u);
  }
}

TEST(FirmwareDataPath, TimeAlignmentWouldShowAOneSampleShift) {
  // The same comparison against truth 10 ms later must be clearly worse: the check above can see a
  // timing error of one sample.
  Rig a(3, false), b(3, false);
  const Errors aligned = compare_with_truth(a, 1200, 0.0);
  const Errors shifted = compare_with_truth(b, 1200, 0.010);
  EXPECT_GT(shifted.gyr, 3.0 * aligned.gyr);
}

TEST(FirmwareDataPath, NineDCarriesTheField) {
  Rig rig(4, true);
  ASSERT_TRUE(rig.ok);
  const Errors e = compare_with_truth(rig, 1000, 0.0);
  ASSERT_GT(e.n, 500);
  // LIS3MDL at 155 Hz, sample-and-hold at the IMU rate: within a few uT of truth (field ~50 uT).
  EXPECT_LT(e.mag, 3.0);
}

TEST(FirmwareDataPath, LatchedDataReadyIsReleasedByTheDriver) {
  for (uint64_t seed : {2u, 6u}) {
    Rig rig(seed, false);
    ASSERT_TRUE(rig.ok);
    TickRecord r;
    uint64_t k = 0;
    for (; k < 300; ++k) rig.run_tick(k, r);
    const PairingStats before = rig.processor->pairer().stats();
    // The upper IMU's INT1 latch hangs until the chip is reset: the driver's watchdog re-arms, then
    // re-initialises; the pairing skips the ticks it cannot bridge and resumes.
    rig.board.sim_imu_model[0]->stick_data_ready(drivers::models::StuckMode::until_reset);
    int paired = 0;
    for (uint64_t end = k + 300; k < end; ++k) paired += rig.run_tick(k, r) ? 1 : 0;
    const PairingStats after = rig.processor->pairer().stats();
    EXPECT_GT(after.skipped_stalled + after.skipped_gap, before.skipped_stalled + before.skipped_gap);
    EXPECT_GT(paired, 200) << "seed " << seed;
    EXPECT_GT(rig.board.upper.imu->counters().reinits, 0u);
    EXPECT_FALSE(rig.status.stream_stalled.load());
  }
}

TEST(FirmwareDataPath, PermanentlyStuckLineIsAFaultUntilReleased) {
  Rig rig(12, false);
  ASSERT_TRUE(rig.ok);
  TickRecord r;
  uint64_t k = 0;
  for (; k < 300; ++k) rig.run_tick(k, r);
  rig.board.sim_imu_model[1]->stick_data_ready(drivers::models::StuckMode::permanent);
  bool flagged = false;
  for (uint64_t end = k + 200; k < end; ++k) {
    rig.run_tick(k, r);
    flagged = flagged || rig.status.stream_stalled.load();
  }
  EXPECT_TRUE(flagged);
  rig.board.sim_imu_model[1]->clear_data_ready_stuck();
  int paired = 0;
  for (uint64_t end = k + 300; k < end; ++k) paired += rig.run_tick(k, r) ? 1 : 0;
  EXPECT_GT(paired, 150);
  EXPECT_FALSE(rig.status.stream_stalled.load());
}

TEST(FirmwareDataPath, ChipSelfResetMidRunIsRepaired) {
  Rig rig(8, false);
  ASSERT_TRUE(rig.ok);
  TickRecord r;
  uint64_t k = 0;
  for (; k < 300; ++k) rig.run_tick(k, r);
  const uint64_t before = rig.processor->pairer().stats().paired;
  rig.board.sim_imu_model[1]->self_reset();  // brown-out: power-on defaults (power-down)
  for (uint64_t end = k + 500; k < end; ++k) rig.run_tick(k, r);
  const uint64_t after = rig.processor->pairer().stats().paired;
  EXPECT_GT(after - before, 350u);  // at most ~1.5 s lost to detection and reconfiguration
  EXPECT_EQ(rig.board.fore.imu->state(), drivers::DriverState::read);
}

TEST(FirmwareDataPath, BusErrorsAreRetriedWithoutLosingTheStream) {
  Rig rig(10, false);
  ASSERT_TRUE(rig.ok);
  TickRecord r;
  uint64_t k = 0;
  for (; k < 200; ++k) rig.run_tick(k, r);
  rig.board.sim_imu_model[0]->fail_next_transfers(2, hal::BusStatus::io_error);
  int paired = 0;
  for (uint64_t end = k + 300; k < end; ++k) paired += rig.run_tick(k, r) ? 1 : 0;
  EXPECT_GT(paired, 280);
  EXPECT_GE(rig.board.upper.imu->counters().bus_errors, 2u);
}

}  // namespace
