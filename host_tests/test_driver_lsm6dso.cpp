// LSM6DSO driver against the register-level chip model: the exact init sequence, unit conversions
// for every full scale (several random seeds), and recovery from each injected fault.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "elbowcal/drivers/lsm6dso.hpp"
#include "elbowcal/drivers/models/lsm6dso_model.hpp"
#include "elbowcal/hal/clock.hpp"
#include "test_portable_inputs.hpp"

namespace hal = elbowcal::hal;
namespace drv = elbowcal::drivers;
namespace models = elbowcal::drivers::models;
using elbowcal::Vec3;

namespace {

constexpr double kG = 9.80665;
constexpr double kDeg = 3.14159265358979323846 / 180.0;

models::Lsm6dsoModelParams model_params(const char* bus = "sim:upper", bool dso32 = false) {
  models::Lsm6dsoModelParams p;
  p.bus.bus_name = bus;
  p.bus.address = 0x6A;
  p.lsm6dso32 = dso32;
  return p;
}

struct Rig {
  explicit Rig(const drv::Lsm6dsoParams& params = {}, const models::Lsm6dsoModelParams& mp = model_params())
      : clock(1'000'000'000), model(clock, mp), imu(model, clock, params) {}

  /// Runs the acquisition loop for `duration_ns` of simulated time; returns the samples.
  std::vector<drv::ImuReading> run(int64_t duration_ns) {
    std::vector<drv::ImuReading> out;
    const int64_t end = clock.now_ns() + duration_ns;
    hal::EdgeEvent edge;
    while (clock.now_ns() < end) {
      // As the firmware's loop: wake early while the driver has an init step due.
      const int64_t due = imu.next_init_step_ns() - clock.now_ns();
      const int64_t timeout = std::max<int64_t>(0, std::min<int64_t>(2 * imu.sample_period_ns(), due));
      const auto w = model.data_ready_line().wait_edge(timeout, edge);
      drv::ImuReading r;
      if (w == hal::EdgeEventSource::Wait::event && imu.on_data_ready(edge.t_ns, r) == drv::ReadStatus::sample)
        out.push_back(r);
      imu.service();
    }
    return out;
  }

  hal::ManualClock clock;
  models::Lsm6dsoModel model;
  drv::Lsm6dso imu;
};

}  // namespace

TEST(DriverLsm6dso, InitSequenceWritesExactlyTheTable) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  const auto writes = rig.model.writes();
  const std::vector<std::pair<uint8_t, uint8_t>> expected = {
      {0x01, 0x00},  // FUNC_CFG_ACCESS: user bank, before WHO_AM_I
      {0x0D, 0x00},  // INT1_CTRL: nothing on INT1 before the reset (then the outputs are read)
      {0x18, 0xE2},  // CTRL9_XL: I3C_disable before the reset (power-on 0xE0)
      {0x12, 0x05},  // CTRL3_C: SW_RESET (IF_INC kept)
      {0x18, 0xE2},  // CTRL9_XL: I3C_disable (table entry; survived the reset)
      {0x12, 0x44},  // CTRL3_C: BDU | IF_INC
      {0x13, 0x00},  // CTRL4_C
      {0x17, 0x00},  // CTRL8_XL: XL_FS_MODE = 0
      {0x10, 0x44},  // CTRL1_XL: 104 Hz, +-16 g (FS code 01)
      {0x11, 0x4C},  // CTRL2_G: 104 Hz, +-2000 dps (FS code 110)
      {0x0B, 0x00},  // COUNTER_BDR_REG1: latched data-ready
      {0x0D, 0x03},  // INT1_CTRL: DRDY_XL | DRDY_G
  };
  ASSERT_EQ(writes.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(writes[i].reg, expected[i].first) << "write " << i;
    EXPECT_EQ(writes[i].value, expected[i].second) << "write " << i;
  }
  // The chip ends up configured as the datasheet says.
  EXPECT_EQ(rig.model.peek(0x12), 0x44);
  EXPECT_EQ(rig.model.configured_odr_hz(), 104.0);
  EXPECT_EQ(rig.imu.sample_period_ns(), 9'615'385);
  EXPECT_EQ(rig.imu.counters().who_am_i_mismatches, 0u);
}

TEST(DriverLsm6dso, DefaultTableIsTheDatasheetConfiguration) {
  Rig rig;
  const auto table = rig.imu.configuration();
  ASSERT_EQ(table.size(), 8u);
  for (const drv::RegisterSetting& s : table) EXPECT_EQ(s.set_bits & s.clear_bits, 0) << "reg " << int(s.reg);
  // The driver applies the constexpr default table.
  for (std::size_t i = 0; i < table.size(); ++i) {
    EXPECT_EQ(table[i].reg, drv::kLsm6dsoDefaultConfiguration[i].reg);
    EXPECT_EQ(table[i].set_bits, drv::kLsm6dsoDefaultConfiguration[i].set_bits);
    EXPECT_EQ(table[i].clear_bits, drv::kLsm6dsoDefaultConfiguration[i].clear_bits);
  }
  // Every bit of CTRL1_XL, CTRL2_G and INT1_CTRL is decided.
  for (const drv::RegisterSetting& s : table) {
    if (s.reg == 0x10 || s.reg == 0x11 || s.reg == 0x0D) {
      EXPECT_EQ(s.set_bits | s.clear_bits, 0xFF);
    }
  }
}

TEST(DriverLsm6dso, DecodeMatchesTheDatasheetSensitivities) {
  Rig rig;  // +-16 g, +-2000 dps
  // temp 0x0100 = 256 LSB -> 26 degC; gyro x 1000 LSB * 70 mdps; accel z 2049 LSB * 0.488 mg; y at -32768.
  const std::array<uint8_t, 14> raw = {0x00, 0x01, 0xE8, 0x03, 0x00, 0x00, 0x18, 0xFC,
                                       0x00, 0x00, 0x00, 0x80, 0x01, 0x08};
  drv::ImuReading r;
  rig.imu.decode(raw, r);
  EXPECT_DOUBLE_EQ(r.temp_c, 26.0);
  EXPECT_NEAR(r.gyr_rad_s.x(), 70.0 * kDeg, 1e-12);
  EXPECT_EQ(r.gyr_rad_s.y(), 0.0);
  EXPECT_NEAR(r.gyr_rad_s.z(), -1000 * 0.070 * kDeg, 1e-12);
  EXPECT_NEAR(r.acc_m_s2.z(), 2049 * 0.488e-3 * kG, 1e-12);
  EXPECT_NEAR(r.acc_m_s2.y(), -32768 * 0.488e-3 * kG, 1e-9);
  EXPECT_TRUE(r.saturated);
}

TEST(DriverLsm6dso, ConversionsAtEveryFullScale) {
  for (const drv::Lsm6dsoVariant& variant : drv::kLsm6dsoVariants) {
    const bool dso32 = std::string(variant.name) == "LSM6DSO32";
    for (const drv::AccelRange& acc : variant.accel) {
      for (const drv::GyroRange& gyr : variant.gyro) {
        drv::Lsm6dsoParams p;
        p.variant = &variant;
        p.accel_range_g = acc.range_g;
        p.gyro_range_dps = gyr.range_dps;
        Rig rig(p, model_params("sim:upper", dso32));
        ASSERT_TRUE(rig.imu.start()) << variant.name << ": " << rig.imu.last_error();
        // The model's independent transcription of the datasheet agrees with the driver's table.
        EXPECT_NEAR(rig.imu.accel_m_s2_per_lsb(), rig.model.accel_m_s2_per_lsb(), 1e-15) << variant.name;
        EXPECT_NEAR(rig.imu.gyro_rad_s_per_lsb(), rig.model.gyro_rad_s_per_lsb(), 1e-15) << variant.name;
        const double acc_fs = acc.range_g * kG;
        const double gyr_fs = gyr.range_dps * kDeg;
        for (unsigned seed = 1; seed <= 5; ++seed) {
          std::mt19937 rng(seed * 7919u + static_cast<unsigned>(acc.range_g * 10000 + gyr.range_dps));
          std::uniform_real_distribution<double> u(-0.95, 0.95);
          models::ImuPhysical phys;
          phys.acc_m_s2 = elbowcal::test::draw3(u, rng) * acc_fs;
          phys.gyr_rad_s = elbowcal::test::draw3(u, rng) * gyr_fs;
          phys.temp_c = 25.0 + 40.0 * u(rng);
          rig.model.set_physical(phys);
          const auto samples = rig.run(30'000'000);
          ASSERT_FALSE(samples.empty());
          const drv::ImuReading& r = samples.back();
          // Within half an LSB: quantisation is the only error.
          for (int i = 0; i < 3; ++i) {
            EXPECT_LE(std::abs(r.acc_m_s2[i] - phys.acc_m_s2[i]), 0.5 * rig.imu.accel_m_s2_per_lsb() + 1e-12);
            EXPECT_LE(std::abs(r.gyr_rad_s[i] - phys.gyr_rad_s[i]), 0.5 * rig.imu.gyro_rad_s_per_lsb() + 1e-12);
          }
          EXPECT_LE(std::abs(r.temp_c - phys.temp_c), 0.5 / 256.0 + 1e-12);
          EXPECT_FALSE(r.saturated);
        }
      }
    }
  }
}

TEST(DriverLsm6dso, SaturationIsFlaggedAndCounted) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  models::ImuPhysical phys;
  phys.acc_m_s2 = Vec3(0.0, 20.0 * kG, 1.0);  // beyond +-16 g
  rig.model.set_physical(phys);
  auto samples = rig.run(50'000'000);
  ASSERT_FALSE(samples.empty());
  EXPECT_TRUE(samples.back().saturated);
  EXPECT_NEAR(samples.back().acc_m_s2.y(), 32767 * 0.488e-3 * kG, 1e-9);
  EXPECT_EQ(rig.imu.counters().saturated_samples, samples.size());
  // Injected saturation on in-range input.
  rig.model.set_physical(models::ImuPhysical{});
  rig.run(30'000'000);
  const uint64_t before = rig.imu.counters().saturated_samples;
  rig.model.saturate_next_samples(3);
  samples = rig.run(100'000'000);
  EXPECT_EQ(rig.imu.counters().saturated_samples - before, 3u);
  EXPECT_FALSE(samples.back().saturated);
}

TEST(DriverLsm6dso, SamplesCarryTheEdgeTimestampAndComeAtTheOdr) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  const auto samples = rig.run(1'000'000'000);
  ASSERT_GE(samples.size(), 100u);
  for (std::size_t i = 1; i < samples.size(); ++i) {
    EXPECT_EQ(samples[i].sequence, samples[i - 1].sequence + 1);
    const int64_t dt = samples[i].t_ns - samples[i - 1].t_ns;
    EXPECT_NEAR(static_cast<double>(dt), 1e9 / 104.0, 1.0);
  }
}

TEST(DriverLsm6dso, WrongWhoAmINamesBusAddressRegisterAndValues) {
  Rig rig;
  rig.model.set_who_am_i(0x00);
  EXPECT_FALSE(rig.imu.start());
  EXPECT_EQ(rig.imu.state(), drv::DriverState::fault);
  EXPECT_STREQ(rig.imu.last_error(), "sim:upper addr 0x6a reg 0x0f (WHO_AM_I): read 0x00, expected 0x6c");
  // Bounded: probe_attempts (6, with back-off) per attempt, max_init_attempts (3) attempts.
  EXPECT_EQ(rig.imu.counters().who_am_i_mismatches, 18u);
  EXPECT_EQ(rig.imu.counters().probe_retries, 15u);
  // Nothing written to an unknown chip but the bank select that precedes WHO_AM_I.
  for (const auto& w : rig.model.writes()) EXPECT_EQ(w.reg, 0x01);
  drv::ImuReading r;
  EXPECT_EQ(rig.imu.on_data_ready(0, r), drv::ReadStatus::not_ready);
}

TEST(DriverLsm6dso, FaultRetryAfterIntervalRecoversWhenTheChipAnswers) {
  Rig rig;
  rig.model.set_who_am_i(0x69);
  EXPECT_FALSE(rig.imu.start());
  rig.run(500'000'000);  // before the retry interval: still fault, no new attempts
  EXPECT_EQ(rig.imu.state(), drv::DriverState::fault);
  EXPECT_EQ(rig.imu.counters().who_am_i_mismatches, 18u);
  rig.model.set_who_am_i(0x6C);
  const auto samples = rig.run(1'000'000'000);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  EXPECT_EQ(rig.imu.counters().reinits, 1u);
  EXPECT_GT(samples.size(), 40u);
}

TEST(DriverLsm6dso, TransientNackDuringInitIsRetried) {
  Rig rig;
  rig.model.fail_next_transfers(1, hal::BusStatus::nack);
  EXPECT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_EQ(rig.imu.counters().bus_errors, 1u);
  EXPECT_EQ(rig.imu.counters().probe_retries, 1u);  // retried after the back-off, same attempt
  EXPECT_STREQ(rig.imu.last_error(),
               "sim:upper addr 0x6a reg 0x01 (FUNC_CFG_ACCESS): write 0x00 failed: nack (Remote I/O error (injected "
               "NACK))");
}

TEST(DriverLsm6dso, PersistentEioEndsInFaultWithBoundedTraffic) {
  Rig rig;
  rig.model.fail_next_transfers(1'000'000, hal::BusStatus::io_error);
  EXPECT_FALSE(rig.imu.start());
  EXPECT_EQ(rig.imu.state(), drv::DriverState::fault);
  EXPECT_EQ(rig.model.transfers(), 18u);  // one bank-select write per probe, 6 probes, 3 attempts
  EXPECT_STREQ(rig.imu.last_error(),
               "sim:upper addr 0x6a reg 0x01 (FUNC_CFG_ACCESS): write 0x00 failed: io_error (Input/output error "
               "(injected EIO))");
}

TEST(DriverLsm6dso, ReadErrorsBelowTheLimitAreCountedWithoutReinit) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  rig.run(100'000'000);
  rig.model.fail_next_transfers(2, hal::BusStatus::nack);
  const auto samples = rig.run(200'000'000);
  EXPECT_EQ(rig.imu.counters().read_errors, 2u);
  EXPECT_EQ(rig.imu.counters().reinits, 0u);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  EXPECT_GT(samples.size(), 15u);
  EXPECT_NE(std::string(rig.imu.last_error()).find("reg 0x20 (OUT_TEMP_L): read of 14 bytes failed: nack"),
            std::string::npos)
      << rig.imu.last_error();
}

TEST(DriverLsm6dso, RepeatedReadErrorsReinitialiseAndRecover) {
  for (const hal::BusStatus kind : {hal::BusStatus::nack, hal::BusStatus::io_error}) {
    Rig rig;
    ASSERT_TRUE(rig.imu.start());
    rig.run(100'000'000);
    rig.model.fail_next_transfers(3, kind);
    const auto samples = rig.run(500'000'000);
    EXPECT_EQ(rig.imu.counters().read_errors, 3u);
    EXPECT_EQ(rig.imu.counters().reinits, 1u);
    EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
    EXPECT_GT(samples.size(), 30u);
  }
}

TEST(DriverLsm6dso, ResetThatNeverSelfClearsEndsInFault) {
  auto mp = model_params();
  mp.reset_duration_ns = 10'000'000'000;  // a hung chip
  Rig rig({}, mp);
  EXPECT_FALSE(rig.imu.start());
  EXPECT_EQ(rig.imu.state(), drv::DriverState::fault);
  EXPECT_EQ(rig.imu.counters().reset_timeouts, 3u);
  EXPECT_STREQ(rig.imu.last_error(),
               "sim:upper addr 0x6a reg 0x12 (CTRL3_C): bit 0x01 did not self-clear after 20 polls 100 us apart "
               "(read 0x05)");
}

TEST(DriverLsm6dso, SelfResetIsCaughtByThePeriodicConfigurationCheck) {
  drv::Lsm6dsoParams p;
  p.retry.config_check_interval_ns = 20'000'000;  // faster than the watchdog (5 periods ~ 48 ms)
  Rig rig(p);
  ASSERT_TRUE(rig.imu.start());
  rig.run(200'000'000);
  rig.model.self_reset();
  EXPECT_EQ(rig.model.peek(0x10), 0x00);  // the chip really lost its configuration
  const auto samples = rig.run(500'000'000);
  EXPECT_EQ(rig.imu.counters().config_repairs, 1u);
  EXPECT_EQ(rig.imu.counters().reinits, 0u);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  EXPECT_EQ(rig.model.peek(0x10), 0x44);
  EXPECT_GT(samples.size(), 40u);
  // One register per check slot: the first one checked after the self-reset names itself (here
  // CTRL9_XL, which lost I3C_disable, or whichever entry comes next).
  EXPECT_NE(std::string(rig.imu.last_error()).find("expected bits"), std::string::npos)
      << rig.imu.last_error();
  EXPECT_NE(std::string(rig.imu.last_error()).find("; reconfiguring"), std::string::npos)
      << rig.imu.last_error();
}

TEST(DriverLsm6dso, SelfResetIsRecoveredWithDefaultParameters) {
  for (unsigned seed = 1; seed <= 4; ++seed) {
    Rig rig;
    ASSERT_TRUE(rig.imu.start());
    std::mt19937 rng(seed);
    rig.run(std::uniform_int_distribution<int64_t>(10'000'000, 2'000'000'000)(rng));
    rig.model.self_reset();
    rig.run(2'000'000'000);
    const auto& c = rig.imu.counters();
    EXPECT_GE(c.config_repairs + c.reinits, 1u) << "seed " << seed;
    EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
    EXPECT_GT(rig.run(100'000'000).size(), 5u);
  }
}

TEST(DriverLsm6dso, WatchdogRearmsAStalledLatchedLine) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  rig.run(100'000'000);
  const uint64_t before = rig.imu.counters().samples;
  rig.model.drop_next_edge();  // missed interrupt: the latched line stays high, no further edges
  const auto samples = rig.run(500'000'000);
  EXPECT_EQ(rig.imu.counters().watchdog_rearms, 1u);
  EXPECT_EQ(rig.imu.counters().reinits, 0u);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  // Lost: the stalled window (5 periods + up to 1) plus the sample read by the re-arm.
  const uint64_t expected = static_cast<uint64_t>(0.5 * 104.0);
  EXPECT_GE(rig.imu.counters().samples - before, expected - 8);
  EXPECT_LE(rig.imu.counters().samples - before, expected);
  ASSERT_GE(samples.size(), 2u);
}

TEST(DriverLsm6dso, StuckLineIsReinitialisedAfterBoundedRearms) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  rig.run(100'000'000);
  rig.model.stick_data_ready(models::StuckMode::until_reset);
  const auto samples = rig.run(1'000'000'000);
  EXPECT_EQ(rig.imu.counters().watchdog_rearms, 3u);
  EXPECT_EQ(rig.imu.counters().reinits, 1u);
  EXPECT_EQ(rig.imu.state(), drv::DriverState::read);
  EXPECT_GT(samples.size(), 50u);  // flowing again after the reset
  EXPECT_NE(std::string(rig.imu.last_error()).find("reg 0x0d (INT1_CTRL): no data-ready edge for 20 periods"),
            std::string::npos)
      << rig.imu.last_error();
}

TEST(DriverLsm6dso, PermanentlyStuckLineKeepsRetryingWithCountedReinits) {
  Rig rig;
  ASSERT_TRUE(rig.imu.start());
  rig.model.stick_data_ready(models::StuckMode::permanent);
  rig.run(2'000'000'000);
  // One re-init per (1 + max_rearms) * watchdog_periods periods: bounded, never a busy loop.
  const uint64_t reinits = rig.imu.counters().reinits;
  EXPECT_GE(reinits, 7u);
  EXPECT_LE(reinits, 11u);
  EXPECT_LE(rig.model.transfers(), 2000u);
}

TEST(DriverLsm6dso, InvalidParametersAreRejectedWithTheValue) {
  drv::Lsm6dsoParams p;
  p.accel_range_g = 32;  // LSM6DSO has no 32 g
  Rig rig(p);
  EXPECT_FALSE(rig.imu.start());
  EXPECT_EQ(rig.imu.state(), drv::DriverState::fault);
  EXPECT_STREQ(rig.imu.last_error(), "LSM6DSO: accelerometer full scale +-32 g is not one of +-2/4/8/16 g");
  p = {};
  p.odr_hz = 100.0;
  hal::ErrorText e;
  EXPECT_FALSE(drv::validate(p, e));
  EXPECT_NE(std::string(e.c_str()).find("100 Hz is not one of"), std::string::npos);
  EXPECT_EQ(drv::find_lsm6dso_variant("LSM6DSOX"), &drv::kLsm6dsoVariants[1]);
  EXPECT_EQ(drv::find_lsm6dso_variant("LSM6DS3"), nullptr);
}

TEST(DriverLsm6dso, WorksOverSpiConventions) {
  auto mp = model_params("sim:spi0.0");
  mp.bus.bus_kind = hal::BusKind::spi;
  mp.bus.address = 0;
  Rig rig({}, mp);
  ASSERT_TRUE(rig.imu.start()) << rig.imu.last_error();
  EXPECT_GT(rig.run(200'000'000).size(), 15u);
}
