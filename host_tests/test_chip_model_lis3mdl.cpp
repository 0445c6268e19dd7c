// The LIS3MDL chip model: defaults, output rates, single-conversion mode, SOFT_RST, BLE, the
// sub-address conventions per bus, and overrun.
#include <gtest/gtest.h>

#include "elbowcal/drivers/models/lis3mdl_model.hpp"
#include "elbowcal/hal/clock.hpp"

namespace hal = elbowcal::hal;
namespace models = elbowcal::drivers::models;
using elbowcal::Vec3;

TEST(ChipModelLis3mdl, PowerOnIsPowerDown) {
  hal::ManualClock clock(0);
  models::Lis3mdlModel m(clock);
  EXPECT_EQ(m.peek(0x0F), 0x3D);
  EXPECT_EQ(m.peek(0x20), 0x10);
  EXPECT_EQ(m.peek(0x22), 0x03);
  clock.advance_ns(1'000'000'000);
  uint8_t status = 0xFF;
  m.read_register(0x27, status);
  EXPECT_EQ(status, 0x00);
  EXPECT_EQ(m.samples_generated(), 0u);
}

TEST(ChipModelLis3mdl, OutputRatesFromOmDoAndFastOdr) {
  struct Case {
    uint8_t ctrl1;
    double rate;
  };
  const Case cases[] = {{0x02, 1000.0}, {0x22, 560.0}, {0x42, 300.0}, {0x62, 155.0},
                        {0x1C, 80.0},   {0x10, 10.0},  {0x00, 0.625}};
  for (const Case& c : cases) {
    hal::ManualClock clock(0);
    models::Lis3mdlModel m(clock);
    ASSERT_EQ(m.write_register(0x20, c.ctrl1), hal::BusStatus::ok);
    ASSERT_EQ(m.write_register(0x22, 0x00), hal::BusStatus::ok);
    EXPECT_EQ(m.configured_odr_hz(), c.rate) << "CTRL_REG1 " << int(c.ctrl1);
  }
}

TEST(ChipModelLis3mdl, SingleConversionThenPowerDown) {
  hal::ManualClock clock(0);
  models::Lis3mdlModel m(clock);
  m.write_register(0x20, 0x1C);  // 80 Hz
  m.write_register(0x22, 0x01);  // single
  clock.advance_ns(100'000'000);
  uint8_t s = 0;
  m.read_register(0x27, s);
  EXPECT_EQ(m.samples_generated(), 1u);
  EXPECT_EQ(m.peek(0x22) & 0x03, 0x03);
}

TEST(ChipModelLis3mdl, SoftResetRestoresConfigurationAndSelfClears) {
  hal::ManualClock clock(0);
  models::Lis3mdlModel m(clock);
  m.write_register(0x20, 0x62);
  m.write_register(0x21, 0x60);
  m.write_register(0x22, 0x00);
  m.write_register(0x21, 0x04);
  EXPECT_EQ(m.peek(0x21), 0x04);
  EXPECT_EQ(m.peek(0x20), 0x10);
  EXPECT_EQ(m.configured_odr_hz(), 0.0);
  clock.advance_ns(100'000);
  uint8_t v = 0xFF;
  m.read_register(0x21, v);
  EXPECT_EQ(v, 0x00);
}

TEST(ChipModelLis3mdl, EncodingBleAndOverrun) {
  hal::ManualClock clock(0);
  models::Lis3mdlModel m(clock);
  m.write_register(0x21, 0x20);  // +-8 gauss: 3421 LSB/gauss
  m.write_register(0x23, 0x02);  // BLE: MSB at the lower address
  m.write_register(0x20, 0x1C);  // 80 Hz
  m.write_register(0x22, 0x00);
  m.set_field_uT(Vec3(50.0, -20.0, 0.0));
  clock.advance_ns(30'000'000);  // two samples, none read
  uint8_t status = 0;
  m.read_register(0x27, status);
  EXPECT_EQ(status & 0x88, 0x88);  // ZYXDA and ZYXOR
  std::array<uint8_t, 6> raw{};
  ASSERT_EQ(m.read_registers(0x28 | 0x80, raw), hal::BusStatus::ok);
  const auto x = static_cast<int16_t>(static_cast<uint16_t>((raw[0] << 8) | raw[1]));
  EXPECT_EQ(x, static_cast<int16_t>(std::nearbyint(0.5 * 3421.0)));
  m.read_register(0x27, status);
  EXPECT_EQ(status & 0x88, 0x00);
}

TEST(ChipModelLis3mdl, SubAddressConventionsPerBus) {
  hal::ManualClock clock(0);
  models::Lis3mdlModelParams p;
  p.bus.bus_kind = hal::BusKind::spi;
  models::Lis3mdlModel spi(clock, p);
  std::array<uint8_t, 2> out{};
  EXPECT_EQ(spi.read_registers(0x0F | 0x80, out), hal::BusStatus::invalid);  // RW is the bus's job
  ASSERT_EQ(spi.read_registers(0x20 | 0x40, out), hal::BusStatus::ok);
  EXPECT_EQ(out[0], 0x10);
  EXPECT_EQ(out[1], 0x00);
  ASSERT_EQ(spi.read_registers(0x20, out), hal::BusStatus::ok);  // no MS bit: same register twice
  EXPECT_EQ(out[1], 0x10);
}

TEST(ChipModelLis3mdl, OutputBurstWrapsFromOutZhToOutXl) {
  hal::ManualClock clock(0);
  models::Lis3mdlModel m(clock);
  m.write_register(0x20, 0x9C);  // TEMP_EN, 80 Hz
  m.write_register(0x22, 0x00);
  m.set_field_uT(Vec3(30.0, 10.0, -40.0));
  m.set_temperature_c(35.0);
  clock.advance_ns(20'000'000);
  std::array<uint8_t, 8> raw{};
  ASSERT_EQ(m.read_registers(0x28 | 0x80, raw), hal::BusStatus::ok);
  EXPECT_EQ(raw[6], raw[0]);
  EXPECT_EQ(raw[7], raw[1]);
  std::array<uint8_t, 2> temp{};
  ASSERT_EQ(m.read_registers(0x2E | 0x80, temp), hal::BusStatus::ok);
  EXPECT_EQ(static_cast<int16_t>(temp[0] | (temp[1] << 8)), 80);  // (35 - 25) * 8
}
