// ST LSM6DSO / LSM6DSOX accelerometer + gyroscope driver, written against hal::RegisterDevice only.
//
// Use (the firmware's acquisition thread owns the driver, the bus and the INT1 line):
//   Lsm6dso imu(bus, clock, params);                // at power-up: the boot wait counts from here
//   imu.set_data_ready_line(&int1);                 // INT1 is checked low before every reset
//   if (!imu.start()) log(imu.last_error());        // boot wait, probe, reset, configure (bounded)
//   loop: wait for the INT1 edge (hal::wait_any_edge or line.wait_edge, timeout ~ 2 periods)
//         on edge:   if (imu.on_data_ready(edge.t_ns, reading) == ReadStatus::sample) push(reading)
//         always:    imu.service();                 // watchdog, config check, one re-init step
//         (wait no longer than imu.next_init_step_ns() while it re-initialises)
// No heap, no exceptions after construction; the tick path is on_data_ready (one 14-byte burst).
// FIFO/timestamp mode is not used: every sample is read on its own data-ready edge and stamped with
// the kernel's edge timestamp (see docs/drivers.md).
#pragma once

#include <array>
#include <cstdint>
#include <span>
#include <string_view>

#include "elbowcal/drivers/lsm6dso_registers.hpp"
#include "elbowcal/drivers/register_driver.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::drivers {

/// Standard gravity [m/s^2] used to convert the datasheet's mg (CGPM 1901), not core's kGravity.
inline constexpr double kStandardGravity_m_s2 = 9.80665;

/// One accelerometer full scale of a variant: CTRL1_XL FS code and sensitivity.
struct AccelRange {
  int range_g;           ///< +- full scale [g]
  uint8_t fs_code;       ///< FS_XL field value (CTRL1_XL b3:2)
  double mg_per_lsb;     ///< sensitivity [mg/LSB]
};
/// One gyroscope full scale: CTRL2_G b3:1 code and sensitivity.
struct GyroRange {
  int range_dps;         ///< +- full scale [deg/s]
  uint8_t fs_code;       ///< FS_G + FS_125 as one 3-bit field (CTRL2_G b3:1)
  double mdps_per_lsb;   ///< sensitivity [mdps/LSB]
};

/// A chip variant is data, not code (as in Linux IIO st_lsm6dsx): add a row to kLsm6dsoVariants.
struct Lsm6dsoVariant {
  const char* name;                   ///< "LSM6DSO", used in config files and messages
  uint8_t who_am_i;                   ///< expected WHO_AM_I (0x0F)
  std::array<AccelRange, 4> accel;    ///< accelerometer full scales
  std::array<GyroRange, 5> gyro;      ///< gyroscope full scales
};

/// [DS12140 Table 2], [DS13106 Table 2] (LSM6DSOX), [DocID032891 Table 2] (LSM6DSO32: +-4..32 g).
inline constexpr Lsm6dsoVariant kLsm6dsoVariants[] = {
    {"LSM6DSO", 0x6C,
     {{{2, 0, 0.061}, {4, 2, 0.122}, {8, 3, 0.244}, {16, 1, 0.488}}},
     {{{125, 1, 4.375}, {250, 0, 8.75}, {500, 2, 17.5}, {1000, 4, 35.0}, {2000, 6, 70.0}}}},
    {"LSM6DSOX", 0x6C,
     {{{2, 0, 0.061}, {4, 2, 0.122}, {8, 3, 0.244}, {16, 1, 0.488}}},
     {{{125, 1, 4.375}, {250, 0, 8.75}, {500, 2, 17.5}, {1000, 4, 35.0}, {2000, 6, 70.0}}}},
    {"LSM6DSO32", 0x6C,
     {{{4, 0, 0.122}, {8, 2, 0.244}, {16, 3, 0.488}, {32, 1, 0.976}}},
     {{{125, 1, 4.375}, {250, 0, 8.75}, {500, 2, 17.5}, {1000, 4, 35.0}, {2000, 6, 70.0}}}},
};

/// nullptr if unknown (case-sensitive, e.g. "LSM6DSOX").
const Lsm6dsoVariant* find_lsm6dso_variant(std::string_view name);
const AccelRange* find_accel_range(const Lsm6dsoVariant& v, int range_g);
const GyroRange* find_gyro_range(const Lsm6dsoVariant& v, int range_dps);

/// The boot time to wait after power-up before the first access [ns]: ST's examples wait BOOT_TIME =
/// 10 ms ("Wait sensor boot time", STMicroelectronics/STMems_Standard_C_drivers,
/// lsm6dso_STdC/examples/lsm6dso_read_data_polling.c); WHO_AM_I is then retried with back-off.
inline constexpr int64_t kLsm6dsoBootWaitNs = 10'000'000;

struct Lsm6dsoParams {
  const Lsm6dsoVariant* variant = &kLsm6dsoVariants[0];  ///< chip variant; default LSM6DSO
  double odr_hz = 104.0;           ///< output data rate [Hz], one of lsm6dso::kOdrTable (both sensors)
  int accel_range_g = 16;          ///< accelerometer full scale [g]
  int gyro_range_dps = 2000;       ///< gyroscope full scale [deg/s]
  DriverRetryParams retry;         ///< bounded retries and watchdogs
  int64_t boot_wait_ns = kLsm6dsoBootWaitNs;  ///< no access before construction + this [ns]
};

/// The configuration table (register, bits to set, bits to clear), in the order it is applied after
/// the software reset. odr_code: lsm6dso::kOdrTable code (both sensors); fs codes from the variant.
constexpr std::array<RegisterSetting, 8> lsm6dso_configuration(uint8_t odr_code, uint8_t accel_fs_code,
                                                               uint8_t gyro_fs_code) {
  namespace r = lsm6dso;
  const auto xl = static_cast<uint8_t>((odr_code << r::kOdrShift) | (accel_fs_code << r::kFsXlShift));
  const auto g = static_cast<uint8_t>((odr_code << r::kOdrShift) | (gyro_fs_code << r::kFsGShift));
  constexpr auto kDrdy = static_cast<uint8_t>(r::kInt1DrdyXl | r::kInt1DrdyG);
  return {{
      // I3C off (set before the reset too; kept here so the run-time check guards it): see
      // lsm6dso_registers.hpp kCtrl9I3cDisable for the references. DEN bits left as they are.
      {r::kCtrl9Xl, r::kCtrl9I3cDisable, 0x00},
      // BDU + IF_INC; active-high push-pull INT pins, 4-wire SPI, no BOOT/SW_RESET, b1 must be 0.
      {r::kCtrl3C, static_cast<uint8_t>(r::kCtrl3Bdu | r::kCtrl3IfInc),
       static_cast<uint8_t>(r::kCtrl3Boot | r::kCtrl3HLactive | r::kCtrl3PpOd | r::kCtrl3Sim | 0x02 |
                            r::kCtrl3SwReset)},
      // Gyro not asleep; INT2 signals stay off INT1.
      {r::kCtrl4C, 0x00, static_cast<uint8_t>(r::kCtrl4SleepG | r::kCtrl4Int2OnInt1)},
      // XL_FS_MODE = 0, so FS code 01 means the variant's largest range (16 g; 32 g on LSM6DSO32).
      {r::kCtrl8Xl, 0x00, r::kCtrl8XlFsMode},
      // Accelerometer ODR + full scale; LPF2 off; reserved b0 = 0.
      {r::kCtrl1Xl, xl, static_cast<uint8_t>(~xl)},
      // Gyroscope ODR + full scale (FS_G + FS_125); reserved b0 = 0.
      {r::kCtrl2G, g, static_cast<uint8_t>(~g)},
      // Latched data-ready (the watchdog handles a stalled line).
      {r::kCounterBdrReg1, 0x00, r::kDataReadyPulsed},
      // Data-ready of both sensors on INT1 and nothing else.
      {r::kInt1Ctrl, kDrdy, static_cast<uint8_t>(~kDrdy)},
  }};
}

/// The project's configuration: 104 Hz (code 4), +-16 g (FS_XL 01), +-2000 dps (FS_G 110).
inline constexpr auto kLsm6dsoDefaultConfiguration = lsm6dso_configuration(0x4, 0x1, 0x6);
static_assert(kLsm6dsoDefaultConfiguration[0].set_bits == 0x02);  // CTRL9_XL: I3C_disable
static_assert(kLsm6dsoDefaultConfiguration[1].set_bits == 0x44);  // CTRL3_C: BDU | IF_INC
static_assert(kLsm6dsoDefaultConfiguration[4].set_bits == 0x44);  // CTRL1_XL: 104 Hz, +-16 g
static_assert(kLsm6dsoDefaultConfiguration[5].set_bits == 0x4C);  // CTRL2_G: 104 Hz, +-2000 dps
static_assert(kLsm6dsoDefaultConfiguration[7].set_bits == 0x03);  // INT1_CTRL: DRDY_XL | DRDY_G

/// Invalid parameters (unknown ODR or full scale) -> false with a message naming the value.
bool validate(const Lsm6dsoParams& params, hal::ErrorText& error);

/// One sample in SI units, in the chip's own axes.
struct ImuReading {
  int64_t t_ns = 0;                  ///< data-ready edge time (kernel CLOCK_MONOTONIC) [ns]
  Vec3 gyr_rad_s = Vec3::Zero();     ///< angular rate [rad/s]
  Vec3 acc_m_s2 = Vec3::Zero();      ///< specific force [m/s^2] (+g up at rest)
  double temp_c = 0.0;               ///< die temperature [degC]
  bool saturated = false;            ///< an axis read +32767 or -32768 (at full scale)
  uint64_t sequence = 0;             ///< samples delivered before this one
};

/// The |acc| ≈ g check after start-up (LSM6DSO, DSOX and DSO32 share WHO_AM_I 0x6C; a DSO32
/// configured as a DSO reads half the acceleration).
struct ScaleCheck {
  enum class State : uint8_t { pending, ok, mismatch };
  State state = State::pending;
  double ratio = 0.0;   ///< mean |acc| over the still window / standard gravity
};
inline constexpr int kScaleCheckSamples = 52;           ///< still samples averaged (0.5 s at 104 Hz) [count]
inline constexpr double kScaleCheckMaxGyro_rad_s = 0.2;  ///< "still": |gyro| below this [rad/s]
inline constexpr double kScaleCheckTolerance = 0.25;     ///< |ratio - 1| above this is a mismatch

class Lsm6dso final : public RegisterDriver {
 public:
  /// Parameters are validated here; invalid ones put the driver in fault with the reason.
  Lsm6dso(hal::RegisterDevice& device, const hal::MonotonicClock& clock, const Lsm6dsoParams& params = {});

  /// Probe, reset and configure (bounded retries). true: read state; false: fault, see last_error().
  bool start();
  /// On a data-ready edge at edge_t_ns: one burst read of OUT_TEMP_L..OUTZ_H_A, converted to SI.
  ReadStatus on_data_ready(int64_t edge_t_ns, ImuReading& out);
  /// Call on every wake-up (edge or timeout): data-ready watchdog, periodic configuration check,
  /// re-initialisation after faults, one step per call. Never sleeps; at most 3 transfers.
  void service();

  /// The INT1 line, read through the GPIO before each reset to check that it dropped (nullptr:
  /// not checked).
  void set_data_ready_line(hal::EdgeEventSource* line) { int1_ = line; }
  /// Result of the |acc| ≈ g check since the last configuration.
  const ScaleCheck& scale_check() const { return scale_; }

  double odr_hz() const { return odr_hz_; }
  int64_t sample_period_ns() const { return period_ns_; }
  const Lsm6dsoVariant& variant() const { return *variant_; }
  /// Conversion factors of the configured full scales.
  double accel_m_s2_per_lsb() const { return acc_scale_; }
  double gyro_rad_s_per_lsb() const { return gyr_scale_; }
  /// Decode a 14-byte burst (OUT_TEMP_L first) into `out` (t_ns and sequence untouched). Public
  /// so the conversion can be tested against the datasheet directly.
  void decode(std::span<const uint8_t, lsm6dso::kSampleBurstLength> raw, ImuReading& out) const;

 private:
  StepResult reset_step(int step, int64_t now_ns) override;
  void on_configured() override;
  void watchdog(int64_t now_ns);
  void update_scale_check(const ImuReading& r);

  const Lsm6dsoVariant* variant_;
  double odr_hz_;
  int64_t period_ns_;
  double acc_scale_;
  double gyr_scale_;
  std::array<RegisterSetting, 8> settings_{};
  hal::EdgeEventSource* int1_ = nullptr;
  int line_checks_ = 0;          ///< INT1 level reads in this reset
  ScaleCheck scale_;
  int still_count_ = 0;
  double still_sum_ = 0.0;
  int64_t last_edge_ns_ = 0;
  int rearms_without_edge_ = 0;
  bool release_line_ = false;  ///< a sample read failed: re-read to release the latched line
};

}  // namespace elbowcal::drivers
