// ST LSM6DSO / LSM6DSOX register map: the subset this project uses. No platform dependencies.
//
// Sources (checked for every value below):
//   [DS]  ST LSM6DSO datasheet DS12140: chapter "Register mapping" (table "Registers address map":
//         addresses, read/write, default values) and chapter "Register description" (one entry per
//         register, cited below as [DS RD <name> (<addr>h)]); Table 2 "Mechanical characteristics"
//         (sensitivities, full scales); Table 4 "Temperature sensor characteristics".
//   [DSX] ST LSM6DSOX datasheet DS13106: same addresses and bit layout for every register used here.
//   [PID] ST's public register-level driver (STMicroelectronics/lsm6dso-pid, lsm6dso_reg.h), used only
//         to cross-check every bit position below (its bit-field structs per register).
// Chapter and table names are cited rather than subsection numbers, which shift between revisions.
#pragma once

#include <cstdint>

namespace elbowcal::drivers::lsm6dso {

// --- Addresses [DS Registers address map] -------------------------------------------------------------------
inline constexpr uint8_t kI2cAddressSa0Low = 0x6A;   ///< [DS "I2C serial interface": SA0] SA0 = 0 (7-bit)
inline constexpr uint8_t kI2cAddressSa0High = 0x6B;  ///< [DS "I2C serial interface": SA0] SA0 = 1

inline constexpr uint8_t kFuncCfgAccess = 0x01;   ///< [DS RD FUNC_CFG_ACCESS (01h)] bank select, in every bank
inline constexpr uint8_t kCounterBdrReg1 = 0x0B;  ///< [DS RD COUNTER_BDR_REG1 (0Bh)]  COUNTER_BDR_REG1
inline constexpr uint8_t kInt1Ctrl = 0x0D;        ///< [DS RD INT1_CTRL (0Dh)]  INT1_CTRL
inline constexpr uint8_t kWhoAmI = 0x0F;          ///< [DS RD WHO_AM_I (0Fh)] WHO_AM_I, read-only
inline constexpr uint8_t kCtrl1Xl = 0x10;         ///< [DS RD CTRL1_XL (10h)] CTRL1_XL
inline constexpr uint8_t kCtrl2G = 0x11;          ///< [DS RD CTRL2_G (11h)] CTRL2_G
inline constexpr uint8_t kCtrl3C = 0x12;          ///< [DS RD CTRL3_C (12h)] CTRL3_C
inline constexpr uint8_t kCtrl4C = 0x13;          ///< [DS RD CTRL4_C (13h)] CTRL4_C
inline constexpr uint8_t kCtrl8Xl = 0x17;         ///< [DS RD CTRL8_XL (17h)] CTRL8_XL
inline constexpr uint8_t kCtrl9Xl = 0x18;         ///< [DS RD CTRL9_XL (18h)] CTRL9_XL
inline constexpr uint8_t kCtrl10C = 0x19;         ///< [DS RD CTRL10_C (19h)] CTRL10_C
inline constexpr uint8_t kStatusReg = 0x1E;       ///< [DS RD STATUS_REG (1Eh)] STATUS_REG, read-only
inline constexpr uint8_t kOutTempL = 0x20;        ///< [DS RD OUT_TEMP_L (20h)] OUT_TEMP_L; 0x21 OUT_TEMP_H
inline constexpr uint8_t kOutxLG = 0x22;          ///< [DS RD OUTX_L_G (22h)] OUTX_L_G .. OUTZ_H_G = 0x27
inline constexpr uint8_t kOutxLA = 0x28;          ///< [DS RD OUTX_L_A (28h)] OUTX_L_A .. OUTZ_H_A = 0x2D
inline constexpr uint8_t kOutzHA = 0x2D;

/// WHO_AM_I value of LSM6DSO and LSM6DSOX [DS RD WHO_AM_I (0Fh)], [DSX RD WHO_AM_I (0Fh)].
inline constexpr uint8_t kWhoAmIValue = 0x6C;

/// One sample: OUT_TEMP_L..OUTZ_H_A, read in one burst [DS Registers address map].
inline constexpr uint8_t kSampleBurstStart = kOutTempL;
inline constexpr uint8_t kSampleBurstLength = 14;

// --- Bits ------------------------------------------------------------------------------------
// CTRL3_C [DS RD CTRL3_C (12h)]: BOOT b7, BDU b6, H_LACTIVE b5, PP_OD b4, SIM b3, IF_INC b2, b1 = 0, SW_RESET b0.
inline constexpr uint8_t kCtrl3Boot = 0x80;
inline constexpr uint8_t kCtrl3Bdu = 0x40;       ///< outputs not updated until MSB and LSB are read
inline constexpr uint8_t kCtrl3HLactive = 0x20;  ///< 1: interrupt pins active low
inline constexpr uint8_t kCtrl3PpOd = 0x10;      ///< 1: open-drain interrupt pins
inline constexpr uint8_t kCtrl3Sim = 0x08;       ///< 1: 3-wire SPI
inline constexpr uint8_t kCtrl3IfInc = 0x04;     ///< address auto-increment in multi-byte access
inline constexpr uint8_t kCtrl3SwReset = 0x01;   ///< software reset, self-clearing
inline constexpr uint8_t kCtrl3Default = 0x04;   ///< [DS Registers address map]: IF_INC set after reset

// INT1_CTRL [DS RD INT1_CTRL (0Dh)]: DEN_DRDY_flag b7, INT1_CNT_BDR b6, FIFO_FULL b5, FIFO_OVR b4, FIFO_TH b3,
// BOOT b2, DRDY_G b1, DRDY_XL b0.
inline constexpr uint8_t kInt1DrdyXl = 0x01;
inline constexpr uint8_t kInt1DrdyG = 0x02;

// CTRL1_XL [DS RD CTRL1_XL (10h)]: ODR_XL[3:0] b7:4, FS[1:0]_XL b3:2, LPF2_XL_EN b1, b0 = 0.
inline constexpr uint8_t kOdrShift = 4;  ///< same position in CTRL1_XL and CTRL2_G
inline constexpr uint8_t kOdrMask = 0xF0;
inline constexpr uint8_t kFsXlShift = 2;
inline constexpr uint8_t kFsXlMask = 0x0C;
inline constexpr uint8_t kLpf2XlEn = 0x02;

// CTRL2_G [DS RD CTRL2_G (11h)]: ODR_G[3:0] b7:4, FS[1:0]_G b3:2, FS_125 b1, b0 = 0. The driver treats b3:1 as one
// 3-bit code: 0 = 250, 1 = 125, 2 = 500, 4 = 1000, 6 = 2000 dps.
inline constexpr uint8_t kFsGShift = 1;
inline constexpr uint8_t kFsGMask = 0x0E;

// CTRL4_C [DS RD CTRL4_C (13h)]: SLEEP_G b6, INT2_on_INT1 b5, DRDY_MASK b3, I2C_disable b2, LPF1_SEL_G b1.
inline constexpr uint8_t kCtrl4SleepG = 0x40;
inline constexpr uint8_t kCtrl4Int2OnInt1 = 0x20;
inline constexpr uint8_t kCtrl4I2cDisable = 0x04;

// FUNC_CFG_ACCESS [DS RD FUNC_CFG_ACCESS (01h)]: FUNC_CFG_ACCESS b7 (embedded functions bank), SHUB_REG_ACCESS b6
// (sensor hub bank); 0x00 selects the user bank, where WHO_AM_I and CTRL3_C are. Zephyr selects it before
// WHO_AM_I (zephyrproject-rtos/zephyr drivers/sensor/st/lsm6dso/lsm6dso.c, lsm6dso_init_chip(),
// lsm6dso_mem_bank_set(ctx, LSM6DSO_USER_BANK)); [PID] lsm6dso_mem_bank_set writes the same two bits.
inline constexpr uint8_t kFuncCfgUserBank = 0x00;

// CTRL9_XL [DS RD CTRL9_XL (18h)]: DEN_X b7, DEN_Y b6, DEN_Z b5, DEN_XL_G b4, DEN_XL_EN b3, DEN_LH b2, I3C_disable b1.
// [PID] lsm6dso_ctrl9_xl_t.i3c_disable is b1. Every reference sets it: ST's example after the reset
// (STMicroelectronics/STMems_Standard_C_drivers lsm6dso_STdC/examples/lsm6dso_read_data_polling.c, "Disable I3C
// interface"), Zephyr before it, because it "stay[s] preserved after s/w reset" (lsm6dso.c, lsm6dso_init_chip()).
inline constexpr uint8_t kCtrl9I3cDisable = 0x02;

// CTRL8_XL [DS RD CTRL8_XL (17h)]: XL_FS_MODE b1. 0 (default): FS_XL code 01 means +-16 g; 1: code 01 means +-2 g.
inline constexpr uint8_t kCtrl8XlFsMode = 0x02;

// COUNTER_BDR_REG1 [DS RD COUNTER_BDR_REG1 (0Bh)]: dataready_pulsed b7. 0 (default): data-ready latched (the line stays
// high until the outputs are read); 1: 75 us pulses.
inline constexpr uint8_t kDataReadyPulsed = 0x80;

// STATUS_REG [DS RD STATUS_REG (1Eh)]: TDA b2, GDA b1, XLDA b0.
inline constexpr uint8_t kStatusXlda = 0x01;
inline constexpr uint8_t kStatusGda = 0x02;
inline constexpr uint8_t kStatusTda = 0x04;

// Power-on / post-reset values of the registers the driver touches [DS Registers address map].
inline constexpr uint8_t kCtrl9XlDefault = 0xE0;

// --- Output data rates [DS RD CTRL1_XL (10h), CTRL2_G (11h): ODR tables]: ODR code -> nominal rate -------------
struct OdrEntry {
  uint8_t code;   ///< ODR_XL / ODR_G field value
  double rate_hz; ///< nominal output data rate [Hz] (high-performance mode)
};
inline constexpr OdrEntry kOdrTable[] = {
    {0x1, 12.5}, {0x2, 26.0}, {0x3, 52.0},   {0x4, 104.0},  {0x5, 208.0},
    {0x6, 416.0}, {0x7, 833.0}, {0x8, 1666.0}, {0x9, 3332.0}, {0xA, 6664.0},
};

// --- Temperature [DS Table 4] ------------------------------------------------------------------
inline constexpr double kTempLsbPerDegC = 256.0;  ///< sensitivity [LSB/degC]
inline constexpr double kTempOffsetDegC = 25.0;   ///< output 0 corresponds to 25 degC

/// Register name for error messages ("?" for registers this project does not use).
constexpr const char* register_name(uint8_t reg) {
  switch (reg) {
    case kFuncCfgAccess: return "FUNC_CFG_ACCESS";
    case kCounterBdrReg1: return "COUNTER_BDR_REG1";
    case kInt1Ctrl: return "INT1_CTRL";
    case kWhoAmI: return "WHO_AM_I";
    case kCtrl1Xl: return "CTRL1_XL";
    case kCtrl2G: return "CTRL2_G";
    case kCtrl3C: return "CTRL3_C";
    case kCtrl4C: return "CTRL4_C";
    case kCtrl8Xl: return "CTRL8_XL";
    case kCtrl9Xl: return "CTRL9_XL";
    case kCtrl10C: return "CTRL10_C";
    case kStatusReg: return "STATUS_REG";
    case kOutTempL: return "OUT_TEMP_L";
    case 0x21: return "OUT_TEMP_H";
    case kOutxLG: return "OUTX_L_G";
    case kOutxLA: return "OUTX_L_A";
    default: return "?";
  }
}

}  // namespace elbowcal::drivers::lsm6dso
