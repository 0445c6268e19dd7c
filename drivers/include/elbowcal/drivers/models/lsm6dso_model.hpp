// Register-level model of the ST LSM6DSO/LSM6DSOX (DS12140) behind hal::RegisterDevice.
// Emulated: WHO_AM_I; power-on defaults; SW_RESET (defaults restored, bit self-clears after
// reset_duration_ns); BOOT (self-clears); ODR_XL/ODR_G (sample schedule with drift); FS_XL (with
// CTRL8_XL XL_FS_MODE), FS_G/FS_125 (sensitivity used when encoding, quantisation, saturation at
// +-32767/-32768); BDU (a pair is not updated between reading its LSB and its MSB); IF_INC
// (auto-increment, else the same register repeats); STATUS_REG XLDA/GDA/TDA cleared by reading the
// outputs; INT1 data-ready (DRDY_XL/DRDY_G) latched or pulsed (COUNTER_BDR_REG1 b7).
// Start-up faults (issue 17): a boot time after power-up during which the chip does not answer;
// register banks (FUNC_CFG_ACCESS 0x01: with the embedded-functions or sensor-hub bank selected,
// 0x02..0x7F reach that bank, where WHO_AM_I and CTRL3_C are not); I3C-only mode: a SW_RESET written
// while the INT1 pin is high and I3C is enabled (CTRL9_XL I3C_disable = 0) leaves the chip deaf on
// I2C/SPI until power_cycle() (Linux st_lsm6dsx_core.c, st_lsm6dsx_reset_device(): "If the first
// interrupt line is asserted during hw reset the device will work in I3C-only mode"). CTRL9_XL's
// I3C_disable survives SW_RESET (Zephyr drivers/sensor/st/lsm6dso/lsm6dso.c, lsm6dso_init_chip():
// "I3C disable stay preserved after s/w reset"); power-on value 0xE0 [DS Registers address map].
// Not emulated: FIFO, embedded functions, filters, self-test, OIS, sensor hub (their banks only store).
// Sensitivities are transcribed from the datasheet independently of the driver's tables, so a typo
// in either shows up in the tests.
#pragma once

#include <cstdint>

#include "elbowcal/drivers/models/chip_model.hpp"
#include "elbowcal/types.hpp"

namespace elbowcal::drivers::models {

/// The physical input the next sample encodes, in the chip's axes.
struct ImuPhysical {
  Vec3 gyr_rad_s = Vec3::Zero();                 ///< angular rate [rad/s]
  Vec3 acc_m_s2 = Vec3(0.0, 0.0, 9.80665);       ///< specific force [m/s^2]; default: flat at rest
  double temp_c = 25.0;                          ///< die temperature [degC]
};

/// Optional back door driven by a simulator: queried once per sample with the sample's time.
class ImuMotionSource {
 public:
  virtual ~ImuMotionSource() = default;
  virtual ImuPhysical imu_at(int64_t t_ns) = 0;
};

struct Lsm6dsoModelParams {
  ModelBusParams bus{"sim:lsm6dso", 0x6A, hal::BusKind::i2c, 0.0};
  uint8_t who_am_i = 0x6C;              ///< identity (wrong-WHO_AM_I fault: anything else)
  bool lsm6dso32 = false;               ///< LSM6DSO32 full scales (+-4..32 g) instead of +-2..16 g
  int64_t reset_duration_ns = 50'000;   ///< SW_RESET busy time [ns] (model assumption)
  int64_t boot_duration_ns = 10'000'000;  ///< BOOT busy time [ns] (model assumption)
  /// After power-up (construction, power_cycle()) the chip does not answer for this long [ns].
  /// 0: at once (register-level tests). The simulated board uses kLsm6dsoPowerOnBootNs.
  int64_t power_on_boot_ns = 0;
};

/// The boot time ST's examples wait after power-up before the first access: BOOT_TIME = 10 ms
/// (STMicroelectronics/STMems_Standard_C_drivers, lsm6dso_STdC/examples/lsm6dso_read_data_polling.c,
/// "Wait sensor boot time"). The model takes it as the time the chip is really busy.
inline constexpr int64_t kLsm6dsoPowerOnBootNs = 10'000'000;

class Lsm6dsoModel final : public ChipModel {
 public:
  Lsm6dsoModel(const hal::MonotonicClock& clock, const Lsm6dsoModelParams& params = {});

  // --- back door ---
  /// The physical values that the following samples encode (until changed).
  void set_physical(const ImuPhysical& physical) { physical_ = physical; }
  /// Query `source` for every sample instead (nullptr: use set_physical's values).
  void set_motion_source(ImuMotionSource* source) { source_ = source; }
  /// The next `count` samples read full scale on every axis (+32767, sign of the input).
  void saturate_next_samples(int count) { saturate_count_ = count; }
  /// Change the identity (survives resets).
  void set_who_am_i(uint8_t value);
  /// Remove and restore the supply: power-on values (CTRL9_XL 0xE0 too), out of I3C-only mode,
  /// then power_on_boot_ns of silence.
  void power_cycle();

  // --- inspection ---
  /// Sensitivities of the current configuration [SI unit per LSB].
  double accel_m_s2_per_lsb() const;
  double gyro_rad_s_per_lsb() const;
  /// Raw codes of the last generated sample: temp, gyro x/y/z, accel x/y/z.
  const std::array<int16_t, 7>& last_raw() const { return latest_; }
  /// The chip took a SW_RESET with INT1 high and I3C enabled: deaf on I2C/SPI until power_cycle().
  bool i3c_only() const { return i3c_only_; }
  /// SW_RESETs written so far, and the INT1 pin level / CTRL9_XL at the latest one.
  uint64_t software_resets() const { return resets_; }
  bool int1_high_at_last_reset() const { return int1_high_at_reset_; }
  uint64_t resets_with_int1_high() const { return resets_int1_high_; }
  uint8_t ctrl9_xl_at_last_reset() const { return ctrl9_at_reset_; }
  /// FUNC_CFG_ACCESS (0x01) as written: bit 7 embedded functions, bit 6 sensor hub.
  uint8_t bank_select() const { return regs_[0x01]; }

 private:
  void load_defaults() override;
  void on_write(uint8_t reg, uint8_t value) override;
  bool writable(uint8_t reg) const override;
  uint8_t on_read(uint8_t reg) override;
  void on_read_done() override;
  bool decode_address(uint8_t sub_address, uint8_t& first, bool& increment) const override;
  void generate_sample(int64_t t_ns) override;
  bool data_ready_level() const override;
  bool data_ready_pulsed() const override;
  void on_time(int64_t now_ns) override;
  const char* unresponsive_reason(int64_t now_ns) const override;
  bool user_bank() const { return (regs_[0x01] & 0xC0) == 0; }
  void update_odr();
  void publish(int pair);
  void software_reset(int64_t now_ns);

  Lsm6dsoModelParams params_;
  std::array<uint8_t, kRegisterCount> other_bank_{};  ///< embedded-functions / sensor-hub bank (stores only)
  int64_t boot_until_ns_ = 0;
  bool i3c_only_ = false;
  uint64_t resets_ = 0;
  uint64_t resets_int1_high_ = 0;
  bool int1_high_at_reset_ = false;
  uint8_t ctrl9_at_reset_ = 0;
  ImuPhysical physical_;
  ImuMotionSource* source_ = nullptr;
  int saturate_count_ = 0;
  int64_t reset_done_ns_ = 0;
  int64_t boot_done_ns_ = 0;
  uint64_t xl_divider_ = 1;  ///< accel updates every n-th tick when ODR_XL < ODR_G
  uint64_t g_divider_ = 1;
  uint64_t sample_count_ = 0;
  std::array<int16_t, 7> latest_{};       ///< newest sample per output pair (0x20 + 2 i)
  std::array<bool, 7> held_{};            ///< BDU: LSB read, MSB not yet
  std::array<bool, 7> pending_{};         ///< a newer sample waits for the hold to end
  std::array<bool, 7> read_low_{};        ///< this transaction read the pair's LSB
  std::array<bool, 7> read_high_{};       ///< ... and its MSB
};

}  // namespace elbowcal::drivers::models
