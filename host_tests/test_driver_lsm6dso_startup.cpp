// LSM6DSO start-up as the chip demands (issue 17) and the resumable re-initialisation (issue 14),
// against the chip model: I3C-only mode after a reset with INT1 high, register banks, the boot time,
// the WHO_AM_I back-off, one short step per service() call, and the |acc| = g variant check.
#include <gtest/gtest.h>

#include <algorithm>
#include <cstring>
#include <string>

#include "elbowcal/drivers/lsm6dso.hpp"
#include "elbowcal/drivers/models/lsm6dso_model.hpp"
#include "elbowcal/hal/clock.hpp"

namespace hal = elbowcal::hal;
namespace drv = elbowcal::drivers;
namespace models = elbowcal::drivers::models;
using elbowcal::Vec3;

namespace {

models::Lsm6dsoModelParams model_params(int64_t boot_ns = 0, bool dso32 = false) {
  models::Lsm6dsoModelParams p;
  p.bus.bus_name = "sim:upper";
  p.bus.address = 0x6A;
  p.power_on_boot_ns = boot_ns;
  p.lsm6dso32 = dso32;
  return p;
}

struct Rig {
  explicit Rig(const models::Lsm6dsoModelParams& mp = model_params(), const drv::Lsm6dsoParams& params = {})
      : clock(1'000'000'000), model(clock, mp), imu(model, clock, params) {
    imu.set_data_ready_line(&model.data_ready_line());
  }

  /// The acquisition loop for duration_ns; tracks the clock time and transfers spent in service().
  int run(int64_t duration_ns) {
    int samples = 0;
    const int64_t end = clock.now_ns() + duration_ns;
    hal::EdgeEvent edge;
    while (clock.now_ns() < end) {
      const int64_t due = imu.next_init_step_ns() - clock.now_ns();
      const int64_t timeout = std::max<int64_t>(0, std::min<int64_t>(2 * imu.sample_period_ns(), due));
      drv::ImuReading r;
      if (model.data_ready_line().wait_edge(timeout, edge) == hal::EdgeEventSource::Wait::event &&
          imu.on_data_ready(edge.t_ns, r) == drv::ReadStatus::sample)
        ++samples;
      const int64_t t0 = clock.now_ns();
      const uint64_t n0 = model.transfers();
      imu.service();
      max_service_clock_ns = std::max(max_service_clock_ns, clock.now_ns() - t0);
      max_service_transfers = std::max(max_service_transfers, model.transfers() - n0);
      if (timeout == 0 && clock.now_ns() == t0) clock.advance_ns(1'000);  // a step that was due: time moves on
    }
    return samples;
  }

  hal::ManualClock clock;
  models::Lsm6dsoModel model;
  drv::Lsm6dso imu;
  int64_t max_service_clock_ns = 0;
  uint64_t max_service_transfers = 0;
};

/// What the previous driver (before issue 17) did on start: WHO_AM_I, then SW_RESET at once.
void old_reset_sequence(models::Lsm6dsoModel& m) {
  uint8_t who = 0;
  m.read_register(0x0F, who);
  m.write_register(0x12, 0x05);
}

/// The chip as a previous run left it: streaming with data-ready latched on INT1, I3C enabled (the
/// old table did not set I3C_disable), outputs unread, so INT1 is high.
void leave_streaming_with_i3c_enabled(Rig& rig) {
  ASSERT_EQ(rig.model.write_register(0x10, 0x44), hal::BusStatus::ok);
  ASSERT_EQ(rig.model.write_register(0x11, 0x4C), hal::BusStatus::ok);
  ASSERT_EQ(rig.model.write_register(0x0D, 0x03), hal::BusStatus::ok);
  ASSERT_EQ(rig.model.write_register(0x18, 0xE0), hal::BusStatus::ok);
  rig.clock.advance_ns(50'000'000);
  ASSERT_TRUE(rig.model.data_ready_line().level());
}

}  // namespace

// ---- the model ------------------------------------------------------------------------------

TEST(Lsm6dsoStartup, ModelGoesI3cOnlyOnAResetWithInt1HighAndI3cEnabled) {
  Rig rig;
  leave_streaming_with_i3c_enabled(rig);
  old_reset_sequence(rig.model);
  EXPECT_TRUE(rig.model.i3c_only());
  uint8_t who = 0;
  EXPECT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::nack);
  EXPECT_NE(std::string(rig.model.last_error()).find("I3C-only"), std::string::npos) << rig.model.last_error();
  rig.model.power_cycle();
  EXPECT_FALSE(rig.model.i3c_only());
  EXPECT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::ok);
  EXPECT_EQ(who, 0x6C);
  EXPECT_EQ(rig.model.peek(0x18), 0xE0);  // power-on value again
}

TEST(Lsm6dsoStartup, ModelSurvivesTheResetWithI3cDisabledOrInt1Low) {
  {
    Rig rig;
    leave_streaming_with_i3c_enabled(rig);
    ASSERT_EQ(rig.model.write_register(0x18, 0xE2), hal::BusStatus::ok);
    old_reset_sequence(rig.model);
    EXPECT_FALSE(rig.model.i3c_only());
    EXPECT_EQ(rig.model.peek(0x18), 0xE2);  // I3C_disable kept through SW_RESET
  }
  {
    Rig rig;
    leave_streaming_with_i3c_enabled(rig);
    std::array<uint8_t, 14> raw{};
    ASSERT_EQ(rig.model.write_register(0x0D, 0x00), hal::BusStatus::ok);
    ASSERT_EQ(rig.model.read_registers(0x20, raw), hal::BusStatus::ok);
    EXPECT_FALSE(rig.model.data_ready_line().level());
    old_reset_sequence(rig.model);
    EXPECT_FALSE(rig.model.i3c_only());
  }
}

TEST(Lsm6dsoStartup, ModelBankSelectHidesTheUserRegisters) {
  Rig rig;
  ASSERT_EQ(rig.model.write_register(0x01, 0x80), hal::BusStatus::ok);  // embedded functions bank
  uint8_t who = 0xFF;
  ASSERT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::ok);
  EXPECT_EQ(who, 0x00);
  ASSERT_EQ(rig.model.write_register(0x12, 0x05), hal::BusStatus::ok);  // not CTRL3_C in this bank
  EXPECT_EQ(rig.model.software_resets(), 0u);
  ASSERT_EQ(rig.model.write_register(0x01, 0x00), hal::BusStatus::ok);
  ASSERT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::ok);
  EXPECT_EQ(who, 0x6C);
}

TEST(Lsm6dsoStartup, ModelDoesNotAnswerDuringItsBootTime) {
  Rig rig(model_params(models::kLsm6dsoPowerOnBootNs));
  uint8_t who = 0;
  EXPECT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::nack);
  rig.clock.advance_ns(models::kLsm6dsoPowerOnBootNs - 1);
  EXPECT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::nack);
  rig.clock.advance_ns(1);
  EXPECT_EQ(rig.model.read_register(0x0F, who), hal::BusStatus::ok);
  // SPI has no acknowledge: a booting chip reads 0x00.
  models::Lsm6dsoModelParams spi = model_params(models::kLsm6dsoPowerOnBootNs);
  spi.bus.bus_kind = hal::BusKind::spi;
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock, spi);
  who = 0xFF;
  EXPECT_EQ(m.read_register(0x0F, who), hal::BusStatus::ok);
  EXPECT_EQ(who, 0x00);
}

// ---- the driver's start-up ------------------------------------------------------------------

TEST(Lsm6dsoStartup, OldSequenceLeavesTheChipDeafAfterARestartWithInt1High) {
  Rig rig;
  leave_streaming_with_i3c_enabled(rig);
  old_reset_sequence(rig.model);
  // No driver can reach the chip now, whatever it does: only a power cycle helps.
  EXPECT_FALSE(rig.imu.start());
  EXPECT_NE(std::string(rig.imu.last_error()).find("I3C-only"), std::string::npos) << rig.imu.last_error();
}

TEST(Lsm6dsoStartup, RestartWithInt1HighResetsWithTheLineLowAndI3cDisabled) {
  Rig rig;
  leave_streaming_with_i3c_enabled(rig);
  ASSERT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_FALSE(rig.model.i3c_only());
  EXPECT_EQ(rig.model.software_resets(), 1u);
  EXPECT_FALSE(rig.model.int1_high_at_last_reset());        // INT1_CTRL = 0 and the outputs read first
  EXPECT_EQ(rig.model.ctrl9_xl_at_last_reset() & 0x02, 0x02);  // I3C_disable set before the reset
  EXPECT_EQ(rig.imu.counters().int1_high_at_reset, 0u);
  EXPECT_GT(rig.run(200'000'000), 15);
}

TEST(Lsm6dsoStartup, Int1StuckHighIsReportedThroughTheGpioAndTheResetStaysSafe) {
  Rig rig;
  leave_streaming_with_i3c_enabled(rig);
  rig.model.stick_data_ready(models::StuckMode::until_reset);
  ASSERT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_EQ(rig.imu.counters().int1_high_at_reset, 1u);
  EXPECT_STREQ(rig.imu.last_error(),
               "sim:upper addr 0x6a reg 0x0d (INT1_CTRL): sim:upper data-ready still high after INT1_CTRL = 0x00 and "
               "reading the outputs; resetting with I3C disabled");
  EXPECT_TRUE(rig.model.int1_high_at_last_reset());
  EXPECT_FALSE(rig.model.i3c_only());  // I3C_disable was set before the reset
}

TEST(Lsm6dsoStartup, UserBankIsSelectedBeforeWhoAmI) {
  Rig rig;
  ASSERT_EQ(rig.model.write_register(0x01, 0x80), hal::BusStatus::ok);  // a previous run's bank
  ASSERT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_EQ(rig.imu.counters().who_am_i_mismatches, 0u);
  EXPECT_EQ(rig.model.bank_select(), 0x00);
}

TEST(Lsm6dsoStartup, OldStartAtPowerUpFailsAndTheBootWaitPasses) {
  // The old start: no boot wait, one WHO_AM_I per attempt, three attempts back to back.
  drv::Lsm6dsoParams old_params;
  old_params.boot_wait_ns = 0;
  old_params.retry.probe_attempts = 1;
  Rig old_rig(model_params(models::kLsm6dsoPowerOnBootNs), old_params);
  EXPECT_FALSE(old_rig.imu.start());
  EXPECT_EQ(old_rig.imu.state(), drv::DriverState::fault);

  Rig rig(model_params(models::kLsm6dsoPowerOnBootNs));
  const int64_t power_up = rig.clock.now_ns();
  ASSERT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_EQ(rig.imu.counters().probe_retries, 0u);  // the documented wait was enough
  EXPECT_EQ(rig.imu.counters().bus_errors, 0u);
  EXPECT_GE(rig.clock.now_ns() - power_up, models::kLsm6dsoPowerOnBootNs);
}

TEST(Lsm6dsoStartup, WhoAmIBackOffIsBounded) {
  Rig slow(model_params(30'000'000));  // boots 3x slower than documented: the back-off covers it
  ASSERT_TRUE(slow.imu.start()) << slow.imu.last_error();
  EXPECT_GT(slow.imu.counters().probe_retries, 0u);

  Rig dead(model_params(10'000'000'000));  // never answers in time
  const int64_t t0 = dead.clock.now_ns();
  EXPECT_FALSE(dead.imu.start());
  const int64_t spent = dead.clock.now_ns() - t0;
  // 10 ms boot wait + 3 attempts x (1+2+4+8+16 ms back-off) + 2 x 1 ms between attempts.
  EXPECT_EQ(spent, 10'000'000 + 3 * 31'000'000 + 2 * 1'000'000);
  EXPECT_NE(std::string(dead.imu.last_error()).find("still booting"), std::string::npos) << dead.imu.last_error();
}

// ---- resumable re-initialisation ---------------------------------------------------------------

TEST(Lsm6dsoStartup, ServiceNeverWaitsDuringReinitAndDoesFewTransfers) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  rig.run(100'000'000);
  rig.max_service_clock_ns = 0;
  rig.max_service_transfers = 0;
  rig.model.fail_next_transfers(3, hal::BusStatus::nack);  // three failed reads: re-init
  rig.run(300'000'000);
  rig.model.self_reset();  // caught by the configuration check: repair
  rig.run(1'500'000'000);
  rig.model.stick_data_ready(models::StuckMode::until_reset);  // watchdog re-init
  rig.run(1'000'000'000);
  // Three recoveries (the self-reset is caught by the watchdog or the configuration check).
  EXPECT_GE(rig.imu.counters().reinits + rig.imu.counters().config_repairs, 3u);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  // The manual clock only moves when someone sleeps: service() never did.
  EXPECT_EQ(rig.max_service_clock_ns, 0);
  // A step is at most a table entry (read, write, read back) plus the watchdog's burst.
  EXPECT_LE(rig.max_service_transfers, 4u);
  EXPECT_GT(rig.run(200'000'000), 15);
}

TEST(Lsm6dsoStartup, ReinitWhileStreamingResetsWithInt1Low) {
  // The re-init's steps are spread over service() calls (here every 2 ms, as another chip's edges
  // would wake the loop), so samples keep coming between reading the outputs and the reset: only
  // INT1_CTRL = 0 keeps the latched line low until the reset.
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  for (int i = 0; i < 5; ++i) {
    rig.model.fail_next_transfers(3, hal::BusStatus::nack);
    for (int k = 0; k < 100; ++k) {
      rig.clock.advance_ns(2'000'000);
      drv::ImuReading r;
      rig.imu.on_data_ready(rig.clock.now_ns(), r);
      rig.imu.service();
    }
    ASSERT_EQ(rig.imu.state(), drv::DriverState::read) << rig.imu.last_error();
  }
  EXPECT_EQ(rig.model.software_resets(), 6u);
  EXPECT_EQ(rig.model.resets_with_int1_high(), 0u);
  EXPECT_FALSE(rig.model.i3c_only());
}

TEST(Lsm6dsoStartup, RuntimeCheckGuardsI3cDisable) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  ASSERT_EQ(rig.model.write_register(0x18, 0xE0), hal::BusStatus::ok);  // I3C back on
  rig.run(1'200'000'000);
  EXPECT_EQ(rig.imu.counters().config_repairs, 1u);
  EXPECT_EQ(rig.model.peek(0x18), 0xE2);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
}

// ---- the variant check (LSM6DSO / DSOX / DSO32 share WHO_AM_I 0x6C) -------------------------------

TEST(Lsm6dsoStartup, Dso32ConfiguredAsDsoIsReportedAsAScaleMismatch) {
  Rig rig(model_params(0, true));  // an LSM6DSO32 on the board, the default variant LSM6DSO configured
  ASSERT_TRUE(rig.imu.start());
  rig.run(1'000'000'000);
  EXPECT_EQ(rig.imu.scale_check().state, drv::ScaleCheck::State::mismatch);
  EXPECT_NEAR(rig.imu.scale_check().ratio, 0.5, 0.01);
  EXPECT_EQ(rig.imu.counters().scale_mismatches, 1u);
  EXPECT_NE(std::string(rig.imu.last_error()).find("reads 0.50 g, expected 1 g"), std::string::npos)
      << rig.imu.last_error();

  drv::Lsm6dsoParams right;
  right.variant = drv::find_lsm6dso_variant("LSM6DSO32");
  Rig ok(model_params(0, true), right);
  ASSERT_TRUE(ok.imu.start());
  ok.run(1'000'000'000);
  EXPECT_EQ(ok.imu.scale_check().state, drv::ScaleCheck::State::ok);
  EXPECT_NEAR(ok.imu.scale_check().ratio, 1.0, 0.01);
}

TEST(Lsm6dsoStartup, ScaleCheckWaitsForRest) {
  Rig rig(model_params(0, true));
  models::ImuPhysical moving;
  moving.gyr_rad_s = Vec3(0.0, 1.0, 0.0);
  rig.model.set_physical(moving);
  ASSERT_TRUE(rig.imu.start());
  rig.run(1'000'000'000);
  EXPECT_EQ(rig.imu.scale_check().state, drv::ScaleCheck::State::pending);
  rig.model.set_physical(models::ImuPhysical{});
  rig.run(1'000'000'000);
  EXPECT_EQ(rig.imu.scale_check().state, drv::ScaleCheck::State::mismatch);
}
