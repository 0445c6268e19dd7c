#include "elbowcal/hal/bus.hpp"

namespace elbowcal::hal {

const char* to_string(BusStatus s) {
  switch (s) {
    case BusStatus::ok: return "ok";
    case BusStatus::nack: return "nack";
    case BusStatus::io_error: return "io_error";
    case BusStatus::invalid: return "invalid";
  }
  return "?";
}

const char* to_string(BusKind k) {
  switch (k) {
    case BusKind::i2c: return "i2c";
    case BusKind::spi: return "spi";
  }
  return "?";
}

}  // namespace elbowcal::hal
