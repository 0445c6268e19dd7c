// The narrow register-bus interface that every chip driver is written against (AP_HAL style).
// Implemented on Linux i2c-dev and spidev (hal/src, see linux_i2c.hpp / linux_spi.hpp) and by the
// register-level chip models (drivers/include/elbowcal/drivers/models).
//
// Address-byte convention (decided here, documented in docs/drivers.md):
//   * `reg` is the chip's 7-bit sub-address, optionally with chip-specific "auto-increment" flag bits
//     that the DRIVER sets (LIS3MDL: 0x80 over I2C, 0x40 over SPI; LSM6DSO: none, it uses IF_INC).
//     The driver asks kind() which convention applies.
//   * The bus adds only its own protocol bits: spidev sets the read bit (0x80 by default, ST and TDK
//     convention) on reads; i2c-dev adds nothing.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace elbowcal::hal {

enum class BusStatus : uint8_t {
  ok = 0,
  nack,      ///< no acknowledge (I2C ENXIO/EREMOTEIO): chip absent or busy
  io_error,  ///< the transfer failed (EIO, bus error, timeout)
  invalid,   ///< bad arguments (length too large, closed bus, register out of range)
};

const char* to_string(BusStatus s);

/// Which wire protocol's sub-address conventions apply (a chip model reports the one it emulates).
enum class BusKind : uint8_t { i2c, spi };

const char* to_string(BusKind k);

/// One chip on one bus. Not thread-safe: one thread owns a device.
class RegisterDevice {
 public:
  /// Largest burst read every implementation supports [bytes].
  static constexpr std::size_t kMaxBurst = 64;

  virtual ~RegisterDevice() = default;
  /// Write one register.
  virtual BusStatus write_register(uint8_t reg, uint8_t value) = 0;
  /// Burst read of out.size() (1..kMaxBurst) bytes starting at reg in ONE bus transaction
  /// (I2C: repeated start; SPI: one chip-select assertion). Whether the chip increments the address
  /// is chip business (see the convention above).
  virtual BusStatus read_registers(uint8_t reg, std::span<uint8_t> out) = 0;
  /// Read one register.
  BusStatus read_register(uint8_t reg, uint8_t& value) { return read_registers(reg, {&value, 1}); }
  /// Human-readable bus name for error messages, e.g. "/dev/i2c-1" or "sim:upper".
  virtual const char* bus_name() const = 0;
  /// Device address (I2C 7-bit address, or SPI chip select).
  virtual uint8_t address() const = 0;
  /// Protocol whose sub-address conventions apply.
  virtual BusKind kind() const = 0;
  /// Text of the last failure (errno text, e.g. "Remote I/O error"), "" when the last transfer
  /// succeeded. Valid until the next transfer. Never allocates.
  virtual const char* last_error() const = 0;
};

}  // namespace elbowcal::hal
