// The LSM6DSO chip model itself: power-on defaults, SW_RESET, IF_INC, BDU, full-scale encoding,
// latched and pulsed data-ready, and the data-ready rate with clock drift.
#include <gtest/gtest.h>

#include <cmath>
#include <random>
#include <vector>

#include "elbowcal/drivers/models/lsm6dso_model.hpp"
#include "elbowcal/hal/clock.hpp"
#include "test_emulator.hpp"
#include "test_portable_inputs.hpp"

namespace hal = elbowcal::hal;
namespace models = elbowcal::drivers::models;
using elbowcal::Vec3;

namespace {

constexpr double kG = 9.80665;

int16_t le16(const uint8_t* p) { return static_cast<int16_t>(static_cast<uint16_t>(p[0] | (p[1] << 8))); }

/// Accel + gyro at 104 Hz with the given full-scale bits, BDU, data-ready on INT1.
void configure(models::Lsm6dsoModel& m, uint8_t ctrl1 = 0x44, uint8_t ctrl2 = 0x4C) {
  ASSERT_EQ(m.write_register(0x12, 0x44), hal::BusStatus::ok);
  ASSERT_EQ(m.write_register(0x10, ctrl1), hal::BusStatus::ok);
  ASSERT_EQ(m.write_register(0x11, ctrl2), hal::BusStatus::ok);
  ASSERT_EQ(m.write_register(0x0D, 0x03), hal::BusStatus::ok);
}

std::array<uint8_t, 14> read_sample(models::Lsm6dsoModel& m) {
  std::array<uint8_t, 14> raw{};
  EXPECT_EQ(m.read_registers(0x20, raw), hal::BusStatus::ok);
  return raw;
}

}  // namespace

TEST(ChipModelLsm6dso, PowerOnDefaults) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  EXPECT_EQ(m.peek(0x0F), 0x6C);
  EXPECT_EQ(m.peek(0x12), 0x04);
  EXPECT_EQ(m.peek(0x18), 0xE0);
  EXPECT_EQ(m.peek(0x02), 0x3F);
  EXPECT_EQ(m.peek(0x10), 0x00);
  EXPECT_EQ(m.peek(0x0D), 0x00);
  clock.advance_ns(1'000'000'000);
  uint8_t status = 0xFF;
  EXPECT_EQ(m.read_register(0x1E, status), hal::BusStatus::ok);
  EXPECT_EQ(status, 0x00);  // powered down: no samples
  EXPECT_EQ(m.samples_generated(), 0u);
  // WHO_AM_I is read-only.
  EXPECT_EQ(m.write_register(0x0F, 0x12), hal::BusStatus::ok);
  EXPECT_EQ(m.peek(0x0F), 0x6C);
}

TEST(ChipModelLsm6dso, SoftwareResetRestoresDefaultsAndSelfClears) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModelParams p;
  p.reset_duration_ns = 80'000;
  models::Lsm6dsoModel m(clock, p);
  configure(m);
  clock.advance_ns(50'000'000);
  uint8_t status = 0;
  m.read_register(0x1E, status);  // the model catches up on access
  EXPECT_EQ(m.samples_generated(), 5u);
  // INT1 is high (unread samples): disable I3C first, or the reset would leave the chip I3C-only.
  ASSERT_EQ(m.write_register(0x18, 0xE2), hal::BusStatus::ok);
  ASSERT_EQ(m.write_register(0x12, 0x05), hal::BusStatus::ok);
  EXPECT_FALSE(m.i3c_only());
  EXPECT_TRUE(m.int1_high_at_last_reset());
  uint8_t ctrl3 = 0;
  m.read_register(0x12, ctrl3);
  EXPECT_EQ(ctrl3, 0x05);  // busy
  clock.advance_ns(79'000);
  m.read_register(0x12, ctrl3);
  EXPECT_EQ(ctrl3, 0x05);
  clock.advance_ns(2'000);
  m.read_register(0x12, ctrl3);
  EXPECT_EQ(ctrl3, 0x04);  // self-cleared, IF_INC default
  EXPECT_EQ(m.peek(0x10), 0x00);
  EXPECT_EQ(m.peek(0x11), 0x00);
  EXPECT_EQ(m.peek(0x0D), 0x00);
  EXPECT_EQ(m.peek(0x18), 0xE2);  // I3C_disable survives SW_RESET (Zephyr lsm6dso.c; see the model header)
  EXPECT_EQ(m.configured_odr_hz(), 0.0);
}

TEST(ChipModelLsm6dso, AutoIncrementFollowsIfInc) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  std::array<uint8_t, 3> out{};
  ASSERT_EQ(m.read_registers(0x0F, out), hal::BusStatus::ok);  // IF_INC = 1 by default
  EXPECT_EQ(out[0], 0x6C);
  EXPECT_EQ(out[1], 0x00);  // CTRL1_XL
  EXPECT_EQ(out[2], 0x00);
  ASSERT_EQ(m.write_register(0x12, 0x00), hal::BusStatus::ok);  // IF_INC = 0
  ASSERT_EQ(m.read_registers(0x0F, out), hal::BusStatus::ok);
  EXPECT_EQ(out[0], 0x6C);
  EXPECT_EQ(out[1], 0x6C);
  EXPECT_EQ(out[2], 0x6C);
  EXPECT_EQ(m.read_registers(0x80, out), hal::BusStatus::invalid);
}

TEST(ChipModelLsm6dso, FullScaleBitsSetTheEncodingSensitivity) {
  struct Case {
    uint8_t ctrl1, ctrl8;
    double mg_per_lsb;
  };
  // CTRL1_XL FS codes 00/10/11/01 = 2/4/8/16 g; with XL_FS_MODE = 1 code 01 is 2 g [DS 9.12, 9.19].
  const Case cases[] = {{0x40, 0, 0.061}, {0x48, 0, 0.122}, {0x4C, 0, 0.244}, {0x44, 0, 0.488}, {0x44, 0x02, 0.061}};
  for (const Case& c : cases) {
    hal::ManualClock clock(0);
    models::Lsm6dsoModel m(clock);
    ASSERT_EQ(m.write_register(0x17, c.ctrl8), hal::BusStatus::ok);
    configure(m, c.ctrl1);
    models::ImuPhysical phys;
    phys.acc_m_s2 = Vec3(0.3 * kG, -0.7 * kG, 1.0 * kG);
    m.set_physical(phys);
    clock.advance_ns(20'000'000);
    const auto raw = read_sample(m);
    const double per_lsb = c.mg_per_lsb * 1e-3 * kG;
    EXPECT_DOUBLE_EQ(m.accel_m_s2_per_lsb(), per_lsb);
    for (int i = 0; i < 3; ++i)
      EXPECT_EQ(le16(&raw[8 + 2 * i]), static_cast<int16_t>(std::nearbyint(phys.acc_m_s2[i] / per_lsb)));
  }
  // Gyro: FS_125 and FS_G codes 00/01/10/11 = 250/500/1000/2000 dps.
  const std::pair<uint8_t, double> gyro[] = {{0x42, 4.375}, {0x40, 8.75}, {0x44, 17.5}, {0x48, 35.0}, {0x4C, 70.0}};
  for (const auto& [ctrl2, mdps] : gyro) {
    hal::ManualClock clock(0);
    models::Lsm6dsoModel m(clock);
    configure(m, 0x44, ctrl2);
    EXPECT_NEAR(m.gyro_rad_s_per_lsb(), mdps * 1e-3 * 3.14159265358979323846 / 180.0, 1e-18);
  }
}

TEST(ChipModelLsm6dso, QuantisesAndSaturatesAtFullScale) {
  for (unsigned seed = 1; seed <= 5; ++seed) {
    hal::ManualClock clock(0);
    models::Lsm6dsoModel m(clock);
    configure(m, 0x40);  // +-2 g
    std::mt19937 rng(seed);
    std::uniform_real_distribution<double> u(-3.0, 3.0);
    models::ImuPhysical phys;
    phys.acc_m_s2 = elbowcal::test::draw3(u, rng) * kG;
    m.set_physical(phys);
    clock.advance_ns(20'000'000);
    const auto raw = read_sample(m);
    const double per_lsb = 0.061e-3 * kG;
    for (int i = 0; i < 3; ++i) {
      const double expected = std::clamp(std::nearbyint(phys.acc_m_s2[i] / per_lsb), -32768.0, 32767.0);
      EXPECT_EQ(le16(&raw[8 + 2 * i]), static_cast<int16_t>(expected)) << "seed " << seed;
    }
  }
}

TEST(ChipModelLsm6dso, BduHoldsAPairBetweenItsLsbAndMsb) {
  for (const bool bdu : {true, false}) {
    hal::ManualClock clock(0);
    models::Lsm6dsoModel m(clock);
    configure(m);
    if (!bdu) {
      ASSERT_EQ(m.write_register(0x12, 0x04), hal::BusStatus::ok);
    }
    const double per_lsb = 0.488e-3 * kG;  // +-16 g
    const auto raw_a = static_cast<int16_t>(std::nearbyint(-1.0 / per_lsb));  // -209 = 0xFF2F
    const auto raw_b = static_cast<int16_t>(std::nearbyint(1.0 / per_lsb));   // +209 = 0x00D1
    models::ImuPhysical phys;
    phys.acc_m_s2 = Vec3(-1.0, 0.0, 0.0);
    m.set_physical(phys);
    clock.advance_ns(15'000'000);
    uint8_t lo = 0, hi = 0;
    ASSERT_EQ(m.read_register(0x28, lo), hal::BusStatus::ok);
    phys.acc_m_s2 = Vec3(1.0, 0.0, 0.0);
    m.set_physical(phys);
    clock.advance_ns(30'000'000);  // three new samples
    ASSERT_EQ(m.read_register(0x29, hi), hal::BusStatus::ok);
    const int16_t value = static_cast<int16_t>(static_cast<uint16_t>(lo | (hi << 8)));
    if (bdu) {
      EXPECT_EQ(value, raw_a) << "BDU must keep the MSB of the sample whose LSB was read";
    } else {
      const auto torn = static_cast<int16_t>((static_cast<uint16_t>(raw_a) & 0x00FF) |
                                             (static_cast<uint16_t>(raw_b) & 0xFF00));
      EXPECT_EQ(value, torn) << "without BDU the halves come from different samples";
    }
  }
}

TEST(ChipModelLsm6dso, LatchedDataReadyGivesOneEdgeUntilTheOutputsAreRead) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  configure(m);
  auto& line = m.data_ready_line();
  hal::EdgeEvent e;
  ASSERT_EQ(line.wait_edge(20'000'000, e), hal::EdgeEventSource::Wait::event);
  EXPECT_TRUE(line.level());
  // Not read: further samples come, but the line never falls, so no edge.
  EXPECT_EQ(line.wait_edge(100'000'000, e), hal::EdgeEventSource::Wait::timeout);
  EXPECT_GT(m.samples_generated(), 5u);
  read_sample(m);
  const int64_t t_read = clock.now_ns();
  EXPECT_FALSE(line.level());
  ASSERT_EQ(line.wait_edge(20'000'000, e), hal::EdgeEventSource::Wait::event);
  // The edge is the next sample instant, stamped exactly, and the wait returned at that instant.
  EXPECT_GT(e.t_ns, t_read);
  EXPECT_LE(e.t_ns - t_read, 9'615'385);
  EXPECT_EQ(e.t_ns, clock.now_ns());
}

TEST(ChipModelLsm6dso, PulsedModeOverflowsTheEventQueueWhenNotServed) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  configure(m);
  ASSERT_EQ(m.write_register(0x0B, 0x80), hal::BusStatus::ok);  // dataready_pulsed
  clock.advance_ns(20 * 9'615'385 + 1000);
  uint8_t status = 0;
  m.read_register(0x1E, status);  // any access catches up
  EXPECT_EQ(m.edges_generated(), 20u);
  EXPECT_EQ(m.edges_dropped(), 20u - models::ChipModel::kEdgeQueueCapacity);
  EXPECT_EQ(m.data_ready_line().dropped_events(), 4u);
  hal::EdgeEvent e;
  int queued = 0;
  while (m.data_ready_line().wait_edge(0, e) == hal::EdgeEventSource::Wait::event) ++queued;
  EXPECT_EQ(queued, 16);
}

TEST(ChipModelLsm6dso, GyroAtHalfTheAccelRateUpdatesEveryOtherSample) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  configure(m, 0x44, 0x3C);  // XL 104 Hz, G 52 Hz
  EXPECT_EQ(m.configured_odr_hz(), 104.0);
  int gda = 0, xlda = 0;
  for (int i = 0; i < 20; ++i) {
    clock.advance_ns(9'615'385);
    uint8_t status = 0;
    m.read_register(0x1E, status);
    gda += (status & 0x02) ? 1 : 0;
    xlda += (status & 0x01) ? 1 : 0;
    read_sample(m);
  }
  EXPECT_EQ(xlda, 20);
  EXPECT_EQ(gda, 10);
}

TEST(ChipModelLsm6dso, DataReadyRateFollowsTheDrift) {
  for (const double ppm : {-80.0, 0.0, 50.0, 200.0}) {
    hal::ManualClock clock(123'456'789);
    models::Lsm6dsoModelParams p;
    p.bus.drift_ppm = ppm;
    models::Lsm6dsoModel m(clock, p);
    configure(m);
    auto& line = m.data_ready_line();
    hal::EdgeEvent e;
    std::vector<int64_t> t;
    while (t.size() < 6240) {  // 60 s
      ASSERT_EQ(line.wait_edge(50'000'000, e), hal::EdgeEventSource::Wait::event);
      t.push_back(e.t_ns);
      read_sample(m);
    }
    const double rate = static_cast<double>(t.size() - 1) * 1e9 / static_cast<double>(t.back() - t.front());
    const double expected = 104.0 * (1.0 + ppm * 1e-6);
    EXPECT_NEAR((rate / expected - 1.0) * 1e6, 0.0, 0.01) << "ppm " << ppm;  // within 0.01 ppm
  }
}

TEST(ChipModelLsm6dso, TwoDriftingChipsSeparateAtTheirRelativeRate) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModelParams pa, pb;
  pa.bus.drift_ppm = -30.0;
  pb.bus.drift_ppm = 50.0;
  models::Lsm6dsoModel a(clock, pa), b(clock, pb);
  configure(a);
  configure(b);
  clock.advance_ns(100'000'000'000);  // 100 s
  uint8_t s = 0;
  a.read_register(0x1E, s);
  b.read_register(0x1E, s);
  // 10400 samples each nominally; 80 ppm apart -> b ahead by 0.83 samples.
  EXPECT_EQ(a.samples_generated(), 10399u);  // 10400 * (1 - 30e-6) = 10399.7
  EXPECT_EQ(b.samples_generated(), 10400u);  // 10400.5
}

TEST(ChipModelLsm6dso, RunsOnAFasterThanRealTimeClock) {
  // 5x real time: a sample every 1.9 ms of real time. A reader that wakes up later than one period
  // (host scheduling latency times the speed) loses samples, as it would on the real chip, so the
  // lower bound leaves room for a loaded machine. Under an emulator (cross builds) the clock runs
  // slower by the emulator's slowdown, so the reader has the same number of its own instructions per
  // sample period.
  const double speed = 5.0 / elbowcal::test::slowdown();
  hal::ScaledClock clock(speed, 0);
  models::Lsm6dsoModel m(clock);
  const int64_t configure_begin = clock.now_ns();
  configure(m);
  const int64_t configure_end = clock.now_ns();
  auto& line = m.data_ready_line();
  hal::EdgeEvent e;
  int edges = 0;
  int64_t previous = -1;
  const int64_t end = clock.now_ns() + 500'000'000;
  while (clock.now_ns() < end) {
    if (line.wait_edge(20'000'000, e) == hal::EdgeEventSource::Wait::event) {
      ++edges;
      EXPECT_LE(e.t_ns, clock.now_ns());
      EXPECT_GT(e.t_ns, previous);
      previous = e.t_ns;
      read_sample(m);
    }
  }
  EXPECT_LE(edges, 53);
  EXPECT_GE(edges, 10);
  uint8_t status = 0;
  const int64_t read_begin = clock.now_ns();
  m.read_register(0x1E, status);
  const int64_t read_end = clock.now_ns();
  // The chip kept its rate (104 Hz in simulated time, whatever the reader lost): the samples it made
  // are those due between the configuration (ODR anchor) and the last read. The loop may overrun its
  // end by a wake-up latency, so the count is bounded by the clock readings around both, +-1 for the
  // model's rounding of each sample time to the nanosecond. About 52 (0.5 s at 104 Hz).
  const double period_ns = 1e9 / 104.0;
  const double low = std::floor(static_cast<double>(read_begin - configure_end) / period_ns) - 1.0;
  const double high = std::floor(static_cast<double>(read_end - configure_begin) / period_ns) + 1.0;
  const auto samples = static_cast<double>(m.samples_generated());
  EXPECT_GE(samples, low) << "the chip lost its rate";
  EXPECT_LE(samples, high) << "the chip ran fast";
  EXPECT_GE(samples, 50.0);  // at least the 0.5 s of the loop
}

TEST(ChipModelLsm6dso, MotionSourceIsQueriedWithEachSampleTime) {
  struct Ramp final : models::ImuMotionSource {
    std::vector<int64_t> times;
    models::ImuPhysical imu_at(int64_t t_ns) override {
      times.push_back(t_ns);
      models::ImuPhysical p;
      p.gyr_rad_s = Vec3(1e-9 * static_cast<double>(t_ns), 0.0, 0.0);  // rad/s = seconds
      return p;
    }
  } ramp;
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  configure(m);
  m.set_motion_source(&ramp);
  clock.advance_ns(30'000'000);
  const auto raw = read_sample(m);
  ASSERT_EQ(ramp.times.size(), 3u);
  EXPECT_EQ(ramp.times[0], 9'615'385);
  const double expected = 1e-9 * static_cast<double>(ramp.times[2]) / m.gyro_rad_s_per_lsb();
  EXPECT_EQ(le16(&raw[2]), static_cast<int16_t>(std::nearbyint(expected)));
}

TEST(ChipModelLsm6dso, InjectedBusFailuresHaveNoEffect) {
  hal::ManualClock clock(0);
  models::Lsm6dsoModel m(clock);
  m.fail_next_transfers(2, hal::BusStatus::io_error);
  EXPECT_EQ(m.write_register(0x10, 0x44), hal::BusStatus::io_error);
  EXPECT_STREQ(m.last_error(), "Input/output error (injected EIO)");
  uint8_t v = 0;
  EXPECT_EQ(m.read_register(0x0F, v), hal::BusStatus::io_error);
  EXPECT_EQ(m.peek(0x10), 0x00);
  EXPECT_EQ(m.read_register(0x0F, v), hal::BusStatus::ok);
  EXPECT_EQ(v, 0x6C);
  EXPECT_STREQ(m.last_error(), "");
}
