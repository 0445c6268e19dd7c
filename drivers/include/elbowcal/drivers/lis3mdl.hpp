// ST LIS3MDL magnetometer driver (optional, for 9D), written against hal::RegisterDevice only.
//
// Use: Lis3mdl mag(bus, clock, params); mag.start();
//   then either on the DRDY edge: mag.on_data_ready(edge.t_ns, reading)
//   or polled at the tick rate:   mag.poll(clock.now_ns(), reading)  (reads STATUS_REG first)
//   and always: mag.service();
// Multi-byte reads set the chip's auto-increment flag itself: sub-address bit 0x80 over I2C, bit 0x40
// over SPI (the SPI bus adds the read bit 0x80).
#pragma once

#include <array>
#include <cstdint>
#include <span>

#include "elbowcal/drivers/lis3mdl_registers.hpp"
#include "elbowcal/drivers/register_driver.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::drivers {

struct Lis3mdlParams {
  lis3mdl::OperatingMode mode = lis3mdl::OperatingMode::ultra_high;  ///< X/Y and Z operating mode
  bool fast_odr = true;      ///< true: rate from the mode (UHP: 155 Hz); false: from do_code
  uint8_t do_code = 7;       ///< DO[2:0] when fast_odr is false (7 = 80 Hz)
  int range_gauss = 4;       ///< full scale [gauss]: 4, 8, 12 or 16 (Earth's field is ~0.5 G)
  bool temperature = true;   ///< enable the temperature sensor (TEMP_EN)
  DriverRetryParams retry;   ///< bounded retries and watchdogs (watchdog: no new data for
                             ///< watchdog_periods * watchdog_max_rearms periods -> re-init)
};

bool validate(const Lis3mdlParams& params, hal::ErrorText& error);

/// The configuration table (register, bits to set, bits to clear) in the order it is applied after
/// SOFT_RST; continuous conversion is switched on last.
constexpr std::array<RegisterSetting, 5> lis3mdl_configuration(uint8_t mode, bool fast_odr, uint8_t do_code,
                                                               uint8_t fs_code, bool temperature) {
  namespace r = lis3mdl;
  const auto r1 = static_cast<uint8_t>((temperature ? r::kTempEn : 0) | ((mode & 3) << r::kOmShift) |
                                       (fast_odr ? r::kFastOdr : ((do_code & 7) << r::kDoShift)));
  const auto r2 = static_cast<uint8_t>((fs_code & 3) << r::kFsShift);
  const auto r4 = static_cast<uint8_t>((mode & 3) << r::kOmzShift);
  return {{
      // Full scale; REBOOT, SOFT_RST and the reserved bits 0.
      {r::kCtrlReg2, r2, static_cast<uint8_t>(~r2)},
      // Z-axis operating mode as X/Y; little-endian output (BLE = 0).
      {r::kCtrlReg4, r4, static_cast<uint8_t>(~r4)},
      // BDU: no torn samples; FAST_READ off (all 6 bytes are read).
      {r::kCtrlReg5, r::kBdu, static_cast<uint8_t>(~r::kBdu)},
      // Temperature, X/Y operating mode, rate; self-test off.
      {r::kCtrlReg1, r1, static_cast<uint8_t>(~r1)},
      // Continuous conversion: MD = 00, LP = 0, 4-wire SPI.
      {r::kCtrlReg3, 0x00, 0xFF},
  }};
}

/// The project's configuration: ultra-high performance at 155 Hz (FAST_ODR), +-4 gauss, temperature on.
inline constexpr auto kLis3mdlDefaultConfiguration = lis3mdl_configuration(3, true, 0, 0, true);
static_assert(kLis3mdlDefaultConfiguration[3].set_bits == 0xE2);  // CTRL_REG1
static_assert(kLis3mdlDefaultConfiguration[1].set_bits == 0x0C);  // CTRL_REG4: OMZ = UHP

struct MagReading {
  int64_t t_ns = 0;               ///< data-ready edge or poll time [ns]
  Vec3 field_uT = Vec3::Zero();   ///< magnetic field [uT], chip axes
  bool saturated = false;         ///< an axis read +32767 or -32768 (at full scale)
  uint64_t sequence = 0;          ///< samples delivered before this one
};

class Lis3mdl final : public RegisterDriver {
 public:
  Lis3mdl(hal::RegisterDevice& device, const hal::MonotonicClock& clock, const Lis3mdlParams& params = {});
  bool start();
  /// Read the output after a DRDY edge (no STATUS read).
  ReadStatus on_data_ready(int64_t edge_t_ns, MagReading& out);
  /// Read STATUS_REG; if ZYXDA, read the output: sample, no_data, not_ready or error.
  ReadStatus poll(int64_t now_ns, MagReading& out);
  void service();

  double odr_hz() const { return odr_hz_; }
  int64_t sample_period_ns() const { return period_ns_; }
  double uT_per_lsb() const { return scale_; }
  void decode(std::span<const uint8_t, lis3mdl::kSampleBurstLength> raw, MagReading& out) const;

 private:
  StepResult reset_step(int step, int64_t now_ns) override;
  void on_configured() override;
  uint8_t multi() const;
  ReadStatus read_sample(int64_t t_ns, MagReading& out);

  double odr_hz_;
  int64_t period_ns_;
  double scale_;
  std::array<RegisterSetting, 5> settings_{};
  int64_t last_data_ns_ = 0;
  int rearms_without_data_ = 0;
  bool release_line_ = false;  ///< an edge-triggered read failed: re-read to release DRDY
};

}  // namespace elbowcal::drivers
