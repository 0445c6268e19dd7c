// ST LIS3MDL magnetometer register map: the subset this project uses. No platform dependencies.
//
// Sources (checked for every value below):
//   [DS]  ST LIS3MDL datasheet DocID024204: "I2C serial interface" (sub-address MSB = auto-increment),
//         "SPI bus interface" (address byte: bit 7 RW, bit 6 MS = auto-increment), chapter "Register
//         mapping" (address map with defaults), chapter "Register description" (one entry per
//         register, cited as [DS RD <name> (<addr>h)]), Table 2 "Magnetic characteristics"
//         (full scales and sensitivities).
//   [PID] ST's public register-level driver (STMicroelectronics/lis3mdl-pid, lis3mdl_reg.h), used only
//         to cross-check the bit positions, the ODR/mode encoding and the temperature scale.
// Chapter and table names are cited rather than subsection numbers, which shift between revisions.
#pragma once

#include <cstdint>

namespace elbowcal::drivers::lis3mdl {

inline constexpr uint8_t kI2cAddressSa1Low = 0x1C;   ///< [DS I2C serial interface] SDO/SA1 = 0 (7-bit)
inline constexpr uint8_t kI2cAddressSa1High = 0x1E;  ///< [DS I2C serial interface] SDO/SA1 = 1

inline constexpr uint8_t kWhoAmI = 0x0F;     ///< [DS RD WHO_AM_I (0Fh)] WHO_AM_I, read-only
inline constexpr uint8_t kCtrlReg1 = 0x20;   ///< [DS RD CTRL_REG1 (20h)] CTRL_REG1
inline constexpr uint8_t kCtrlReg2 = 0x21;   ///< [DS RD CTRL_REG2 (21h)] CTRL_REG2
inline constexpr uint8_t kCtrlReg3 = 0x22;   ///< [DS RD CTRL_REG3 (22h)] CTRL_REG3
inline constexpr uint8_t kCtrlReg4 = 0x23;   ///< [DS RD CTRL_REG4 (23h)] CTRL_REG4
inline constexpr uint8_t kCtrlReg5 = 0x24;   ///< [DS RD CTRL_REG5 (24h)] CTRL_REG5
inline constexpr uint8_t kStatusReg = 0x27;  ///< [DS RD STATUS_REG (27h)] STATUS_REG
inline constexpr uint8_t kOutXL = 0x28;      ///< [DS RD OUT_X_L (28h)] OUT_X_L .. OUT_Z_H = 0x2D
inline constexpr uint8_t kTempOutL = 0x2E;   ///< [DS RD TEMP_OUT_L (2Eh)] TEMP_OUT_L, 0x2F TEMP_OUT_H

inline constexpr uint8_t kWhoAmIValue = 0x3D;  ///< [DS RD WHO_AM_I (0Fh)]

/// Sub-address flags for multi-byte reads (chip specific, so the driver sets them; see hal/bus.hpp).
inline constexpr uint8_t kI2cAutoIncrement = 0x80;  ///< [DS I2C serial interface] MSB of the sub-address
inline constexpr uint8_t kSpiAutoIncrement = 0x40;  ///< [DS SPI bus interface] MS bit (second bit sent after RW)

/// Output: OUT_X_L..OUT_Z_H, 6 bytes, little-endian int16 (BLE = 0) [DS Register mapping].
inline constexpr uint8_t kSampleBurstLength = 6;

// CTRL_REG1 [DS RD CTRL_REG1 (20h)]: TEMP_EN b7, OM[1:0] b6:5 (X/Y operating mode), DO[2:0] b4:2, FAST_ODR b1, ST b0.
inline constexpr uint8_t kTempEn = 0x80;
inline constexpr uint8_t kOmShift = 5;
inline constexpr uint8_t kOmMask = 0x60;
inline constexpr uint8_t kDoShift = 2;
inline constexpr uint8_t kDoMask = 0x1C;
inline constexpr uint8_t kFastOdr = 0x02;
inline constexpr uint8_t kSelfTest = 0x01;
inline constexpr uint8_t kCtrlReg1Default = 0x10;  ///< [DS Register mapping]: DO = 100 (10 Hz), LP mode

// CTRL_REG2 [DS RD CTRL_REG2 (21h)]: FS[1:0] b6:5, REBOOT b3, SOFT_RST b2 (self-clearing).
inline constexpr uint8_t kFsShift = 5;
inline constexpr uint8_t kFsMask = 0x60;
inline constexpr uint8_t kReboot = 0x08;
inline constexpr uint8_t kSoftRst = 0x04;

// CTRL_REG3 [DS RD CTRL_REG3 (22h)]: LP b5, SIM b2, MD[1:0] b1:0 (00 continuous, 01 single, 1x power-down).
inline constexpr uint8_t kLowPower = 0x20;
inline constexpr uint8_t kSim = 0x04;
inline constexpr uint8_t kMdMask = 0x03;
inline constexpr uint8_t kMdContinuous = 0x00;
inline constexpr uint8_t kCtrlReg3Default = 0x03;  ///< [DS Register mapping]: power-down

// CTRL_REG4 [DS RD CTRL_REG4 (23h)]: OMZ[1:0] b3:2 (Z operating mode), BLE b1 (1: MSB at the lower address).
inline constexpr uint8_t kOmzShift = 2;
inline constexpr uint8_t kOmzMask = 0x0C;
inline constexpr uint8_t kBle = 0x02;

// CTRL_REG5 [DS RD CTRL_REG5 (24h)]: FAST_READ b7, BDU b6.
inline constexpr uint8_t kFastRead = 0x80;
inline constexpr uint8_t kBdu = 0x40;

// STATUS_REG [DS RD STATUS_REG (27h)]: ZYXOR b7, ZYXDA b3.
inline constexpr uint8_t kZyxda = 0x08;
inline constexpr uint8_t kZyxor = 0x80;

/// Operating modes (OM / OMZ field) [DS RD CTRL_REG1 (20h), CTRL_REG4 (23h)].
enum class OperatingMode : uint8_t { low_power = 0, medium = 1, high = 2, ultra_high = 3 };

/// Output data rate with FAST_ODR = 1 per operating mode [DS RD CTRL_REG1 (20h): ODR table]: 1000, 560, 300, 155 Hz.
inline constexpr double kFastOdrRateHz[4] = {1000.0, 560.0, 300.0, 155.0};
/// Output data rate with FAST_ODR = 0 per DO code [DS RD CTRL_REG1 (20h): ODR table] [Hz].
inline constexpr double kDoRateHz[8] = {0.625, 1.25, 2.5, 5.0, 10.0, 20.0, 40.0, 80.0};

/// Full scale [DS Table 2; RD CTRL_REG2 (21h)]: FS code -> range [gauss] and sensitivity [LSB/gauss].
struct FullScaleEntry {
  uint8_t code;
  double range_gauss;
  double lsb_per_gauss;
};
inline constexpr FullScaleEntry kFullScaleTable[] = {
    {0, 4.0, 6842.0}, {1, 8.0, 3421.0}, {2, 12.0, 2281.0}, {3, 16.0, 1711.0}};

inline constexpr double kMicroTeslaPerGauss = 100.0;  ///< 1 G = 1e-4 T

// Temperature [PID lis3mdl_from_lsb_to_celsius]: 8 LSB/degC, 0 = 25 degC (the datasheet gives no scale).
inline constexpr double kTempLsbPerDegC = 8.0;
inline constexpr double kTempOffsetDegC = 25.0;

constexpr const char* register_name(uint8_t reg) {
  switch (reg & 0x3F) {  // strip the auto-increment flags
    case kWhoAmI: return "WHO_AM_I";
    case kCtrlReg1: return "CTRL_REG1";
    case kCtrlReg2: return "CTRL_REG2";
    case kCtrlReg3: return "CTRL_REG3";
    case kCtrlReg4: return "CTRL_REG4";
    case kCtrlReg5: return "CTRL_REG5";
    case kStatusReg: return "STATUS_REG";
    case kOutXL: return "OUT_X_L";
    case kTempOutL: return "TEMP_OUT_L";
    default: return "?";
  }
}

}  // namespace elbowcal::drivers::lis3mdl
