// The narrow register-bus interface that every chip driver is written against (AP_HAL style).
// Implemented on Linux i2c-dev and spidev (hal/src) and by the register-level chip models (drivers/).
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

namespace elbowcal::hal {

enum class BusStatus : uint8_t {
  ok = 0,
  nack,      ///< no acknowledge (I2C): chip absent or busy
  io_error,  ///< the transfer failed (EIO, bus error, timeout)
  invalid,   ///< bad arguments (length too large, closed bus)
};

const char* to_string(BusStatus s);

/// One chip on one bus. Not thread-safe: one thread owns a device.
class RegisterDevice {
 public:
  virtual ~RegisterDevice() = default;
  /// Write one register.
  virtual BusStatus write_register(uint8_t reg, uint8_t value) = 0;
  /// Burst read of out.size() consecutive registers starting at reg (auto-increment).
  virtual BusStatus read_registers(uint8_t reg, std::span<uint8_t> out) = 0;
  /// Read one register.
  BusStatus read_register(uint8_t reg, uint8_t& value) { return read_registers(reg, {&value, 1}); }
  /// Human-readable bus name for error messages, e.g. "/dev/i2c-1" or "sim:upper".
  virtual const char* bus_name() const = 0;
  /// Device address (I2C 7-bit address, or SPI chip select).
  virtual uint8_t address() const = 0;
};

}  // namespace elbowcal::hal
