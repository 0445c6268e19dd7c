// LIS3MDL driver against its chip model: init sequence, the auto-increment flag per bus kind,
// conversions at every full scale (several seeds), polling, faults.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <string>
#include <vector>

#include "elbowcal/drivers/lis3mdl.hpp"
#include "elbowcal/drivers/models/lis3mdl_model.hpp"
#include "elbowcal/hal/clock.hpp"
#include "test_portable_inputs.hpp"

namespace hal = elbowcal::hal;
namespace drv = elbowcal::drivers;
namespace models = elbowcal::drivers::models;
using elbowcal::Vec3;

namespace {

models::Lis3mdlModelParams model_params(hal::BusKind kind = hal::BusKind::i2c) {
  models::Lis3mdlModelParams p;
  p.bus.bus_name = kind == hal::BusKind::i2c ? "sim:mag" : "sim:spi0.1";
  p.bus.address = kind == hal::BusKind::i2c ? 0x1C : 1;
  p.bus.bus_kind = kind;
  return p;
}

struct Rig {
  explicit Rig(const drv::Lis3mdlParams& params = {}, const models::Lis3mdlModelParams& mp = model_params())
      : clock(5'000'000'000), model(clock, mp), mag(model, clock, params) {}

  /// Polls at 100 Hz (the firmware's tick) for duration_ns.
  std::vector<drv::MagReading> poll_for(int64_t duration_ns) {
    std::vector<drv::MagReading> out;
    const int64_t end = clock.now_ns() + duration_ns;
    while (clock.now_ns() < end) {
      clock.advance_ns(10'000'000);
      drv::MagReading r;
      if (mag.poll(clock.now_ns(), r) == drv::ReadStatus::sample) out.push_back(r);
      mag.service();
    }
    return out;
  }

  /// Edge-driven on the DRDY line.
  std::vector<drv::MagReading> edges_for(int64_t duration_ns) {
    std::vector<drv::MagReading> out;
    const int64_t end = clock.now_ns() + duration_ns;
    hal::EdgeEvent e;
    while (clock.now_ns() < end) {
      drv::MagReading r;
      if (model.data_ready_line().wait_edge(2 * mag.sample_period_ns(), e) == hal::EdgeEventSource::Wait::event &&
          mag.on_data_ready(e.t_ns, r) == drv::ReadStatus::sample)
        out.push_back(r);
      mag.service();
    }
    return out;
  }

  hal::ManualClock clock;
  models::Lis3mdlModel model;
  drv::Lis3mdl mag;
};

}  // namespace

TEST(DriverLis3mdl, InitSequenceWritesExactlyTheTable) {
  Rig rig;
  ASSERT_TRUE(rig.mag.start()) << rig.mag.last_error();
  const std::vector<std::pair<uint8_t, uint8_t>> expected = {
      {0x21, 0x04},  // CTRL_REG2: SOFT_RST
      {0x21, 0x00},  // CTRL_REG2: +-4 gauss
      {0x23, 0x0C},  // CTRL_REG4: OMZ = ultra-high performance, little-endian
      {0x24, 0x40},  // CTRL_REG5: BDU
      {0x20, 0xE2},  // CTRL_REG1: TEMP_EN, OM = UHP, FAST_ODR (155 Hz)
      {0x22, 0x00},  // CTRL_REG3: continuous conversion
  };
  const auto writes = rig.model.writes();
  ASSERT_EQ(writes.size(), expected.size());
  for (std::size_t i = 0; i < expected.size(); ++i) {
    EXPECT_EQ(writes[i].reg, expected[i].first) << "write " << i;
    EXPECT_EQ(writes[i].value, expected[i].second) << "write " << i;
  }
  EXPECT_EQ(rig.model.configured_odr_hz(), 155.0);
  EXPECT_DOUBLE_EQ(rig.mag.odr_hz(), 155.0);
  const auto table = rig.mag.configuration();
  ASSERT_EQ(table.size(), drv::kLis3mdlDefaultConfiguration.size());
  for (std::size_t i = 0; i < table.size(); ++i) {
    EXPECT_EQ(table[i].reg, drv::kLis3mdlDefaultConfiguration[i].reg);
    EXPECT_EQ(table[i].set_bits, drv::kLis3mdlDefaultConfiguration[i].set_bits);
    EXPECT_EQ(table[i].clear_bits, drv::kLis3mdlDefaultConfiguration[i].clear_bits);
  }
}

TEST(DriverLis3mdl, ConversionsAtEveryFullScaleOverI2cAndSpi) {
  for (const hal::BusKind kind : {hal::BusKind::i2c, hal::BusKind::spi}) {
    for (const int range : {4, 8, 12, 16}) {
      drv::Lis3mdlParams p;
      p.range_gauss = range;
      Rig rig(p, model_params(kind));
      ASSERT_TRUE(rig.mag.start()) << rig.mag.last_error();
      EXPECT_NEAR(rig.mag.uT_per_lsb(), rig.model.uT_per_lsb(), 1e-15);
      for (unsigned seed = 1; seed <= 5; ++seed) {
        std::mt19937 rng(seed * 31u + static_cast<unsigned>(range));
        std::uniform_real_distribution<double> u(-0.95, 0.95);
        const Vec3 field = elbowcal::test::draw3(u, rng) * (range * 100.0);  // gauss -> uT
        rig.model.set_field_uT(field);
        const auto samples = rig.poll_for(50'000'000);
        ASSERT_FALSE(samples.empty());
        for (int i = 0; i < 3; ++i)
          EXPECT_LE(std::abs(samples.back().field_uT[i] - field[i]), 0.5 * rig.mag.uT_per_lsb() + 1e-12)
              << "range " << range << " axis " << i;
        EXPECT_FALSE(samples.back().saturated);
      }
    }
  }
}

TEST(DriverLis3mdl, WithoutTheAutoIncrementFlagTheChipRepeatsOneRegister) {
  // Guards the convention: the driver must set the flag, the bus does not.
  Rig rig;
  ASSERT_TRUE(rig.mag.start());
  rig.model.set_field_uT(Vec3(40.0, -25.0, 10.0));
  rig.poll_for(20'000'000);
  std::array<uint8_t, 6> plain{};
  std::array<uint8_t, 6> flagged{};
  ASSERT_EQ(rig.model.read_registers(0x28, plain), hal::BusStatus::ok);
  ASSERT_EQ(rig.model.read_registers(0x28 | 0x80, flagged), hal::BusStatus::ok);
  for (uint8_t b : plain) EXPECT_EQ(b, plain[0]);
  EXPECT_NE(flagged[0], flagged[2]);
}

TEST(DriverLis3mdl, EdgeDrivenReadsComeAtTheOdr) {
  Rig rig;
  ASSERT_TRUE(rig.mag.start());
  const auto samples = rig.edges_for(1'000'000'000);
  EXPECT_NEAR(static_cast<double>(samples.size()), 155.0, 2.0);
  for (std::size_t i = 1; i < samples.size(); ++i)
    EXPECT_NEAR(static_cast<double>(samples[i].t_ns - samples[i - 1].t_ns), 1e9 / 155.0, 1.0);
}

TEST(DriverLis3mdl, WrongWhoAmINamesBusAddressRegisterAndValues) {
  Rig rig;
  rig.model.set_who_am_i(0x33);
  EXPECT_FALSE(rig.mag.start());
  EXPECT_EQ(rig.mag.state(), drv::DriverState::fault);
  EXPECT_STREQ(rig.mag.last_error(), "sim:mag addr 0x1c reg 0x0f (WHO_AM_I): read 0x33, expected 0x3d");
}

TEST(DriverLis3mdl, SaturationIsFlagged) {
  Rig rig;
  ASSERT_TRUE(rig.mag.start());
  rig.model.set_field_uT(Vec3(0.0, 0.0, 600.0));  // 6 gauss > +-4 gauss
  const auto samples = rig.poll_for(50'000'000);
  ASSERT_FALSE(samples.empty());
  EXPECT_TRUE(samples.back().saturated);
  EXPECT_GE(rig.mag.counters().saturated_samples, 1u);
}

TEST(DriverLis3mdl, NackAndSelfResetAreRecovered) {
  Rig rig;
  ASSERT_TRUE(rig.mag.start());
  rig.poll_for(100'000'000);
  rig.model.fail_next_transfers(3, hal::BusStatus::nack);
  rig.poll_for(200'000'000);  // 3 failed polls, then the re-init: one short step per 10 ms poll
  EXPECT_EQ(rig.mag.counters().reinits, 1u);
  EXPECT_EQ(rig.mag.state(), drv::DriverState::read);
  rig.model.self_reset();  // back to power-down: no new data
  const auto samples = rig.poll_for(3'000'000'000);
  EXPECT_GE(rig.mag.counters().config_repairs + rig.mag.counters().reinits, 2u);
  EXPECT_EQ(rig.mag.state(), drv::DriverState::read);
  EXPECT_GT(rig.poll_for(100'000'000).size(), 5u);
  EXPECT_FALSE(samples.empty());
}

TEST(DriverLis3mdl, InvalidRangeIsRejected) {
  drv::Lis3mdlParams p;
  p.range_gauss = 5;
  Rig rig(p);
  EXPECT_FALSE(rig.mag.start());
  EXPECT_STREQ(rig.mag.last_error(), "LIS3MDL: full scale +-5 gauss is not one of +-4/8/12/16 gauss");
}
