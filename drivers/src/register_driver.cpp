#include "elbowcal/drivers/register_driver.hpp"

namespace elbowcal::drivers {

const char* to_string(DriverState s) {
  switch (s) {
    case DriverState::reset: return "reset";
    case DriverState::configure: return "configure";
    case DriverState::read: return "read";
    case DriverState::fault: return "fault";
  }
  return "?";
}

const char* to_string(ReadStatus s) {
  switch (s) {
    case ReadStatus::sample: return "sample";
    case ReadStatus::no_data: return "no_data";
    case ReadStatus::not_ready: return "not_ready";
    case ReadStatus::error: return "error";
  }
  return "?";
}

RegisterDriver::RegisterDriver(hal::RegisterDevice& device, const hal::MonotonicClock& clock,
                               const DriverRetryParams& retry, const char* (*register_name)(uint8_t))
    : device_(device), clock_(clock), retry_(retry), register_name_(register_name) {}

bool RegisterDriver::write(uint8_t reg, uint8_t value) {
  const hal::BusStatus st = device_.write_register(reg, value);
  if (st == hal::BusStatus::ok) return true;
  ++counters_.bus_errors;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): write 0x%02x failed: %s (%s)", device_.bus_name(), device_.address(),
             reg, register_name_(reg), value, hal::to_string(st), device_.last_error());
  return false;
}

bool RegisterDriver::read(uint8_t reg, uint8_t& value) {
  const hal::BusStatus st = device_.read_register(reg, value);
  if (st == hal::BusStatus::ok) return true;
  ++counters_.bus_errors;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): read failed: %s (%s)", device_.bus_name(), device_.address(), reg,
             register_name_(reg), hal::to_string(st), device_.last_error());
  return false;
}

bool RegisterDriver::read_burst(uint8_t reg, std::span<uint8_t> out, uint8_t address_flags) {
  const hal::BusStatus st = device_.read_registers(static_cast<uint8_t>(reg | address_flags), out);
  if (st == hal::BusStatus::ok) return true;
  ++counters_.bus_errors;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): read of %zu bytes failed: %s (%s)", device_.bus_name(),
             device_.address(), reg, register_name_(reg), out.size(), hal::to_string(st), device_.last_error());
  return false;
}

bool RegisterDriver::check_who_am_i(uint8_t reg, uint8_t expected) {
  uint8_t value = 0;
  if (!read(reg, value)) return false;
  if (value == expected) return true;
  ++counters_.who_am_i_mismatches;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): read 0x%02x, expected 0x%02x", device_.bus_name(), device_.address(),
             reg, register_name_(reg), value, expected);
  return false;
}

bool RegisterDriver::wait_bit_clear(uint8_t reg, uint8_t bit) {
  uint8_t value = bit;
  for (int i = 0; i < retry_.reset_poll_limit; ++i) {
    clock_.sleep_until_ns(clock_.now_ns() + retry_.reset_poll_interval_ns);
    if (!read(reg, value)) return false;
    if ((value & bit) == 0) return true;
  }
  ++counters_.reset_timeouts;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): bit 0x%02x did not self-clear after %d polls %lld us apart (read 0x%02x)",
             device_.bus_name(), device_.address(), reg, register_name_(reg), bit, retry_.reset_poll_limit,
             static_cast<long long>(retry_.reset_poll_interval_ns / 1000), value);
  return false;
}

bool RegisterDriver::apply_configuration() {
  for (const RegisterSetting& s : table_) {
    uint8_t current = 0;
    if (!read(s.reg, current)) return false;
    const uint8_t wanted = apply_setting(s, current);
    if (!write(s.reg, wanted)) return false;
    uint8_t back = 0;
    if (!read(s.reg, back)) return false;
    if (!satisfies(s, back)) {
      ++counters_.config_verify_failures;
      error_.set("%s addr 0x%02x reg 0x%02x (%s): wrote 0x%02x, read back 0x%02x", device_.bus_name(),
                 device_.address(), s.reg, register_name_(s.reg), wanted, back);
      return false;
    }
  }
  return true;
}

bool RegisterDriver::check_configuration() {
  if (state_ != DriverState::read) return false;
  for (const RegisterSetting& s : table_) {
    uint8_t value = 0;
    if (!read(s.reg, value)) {
      note_read_error();
      return false;
    }
    if (!satisfies(s, value)) {
      ++counters_.config_repairs;
      error_.set("%s addr 0x%02x reg 0x%02x (%s): read 0x%02x, expected bits 0x%02x set and 0x%02x clear; "
                 "reconfiguring",
                 device_.bus_name(), device_.address(), s.reg, register_name_(s.reg), value, s.set_bits,
                 s.clear_bits);
      init_attempts_ = 0;
      state_ = DriverState::configure;
      while (state_ == DriverState::reset || state_ == DriverState::configure) init_step();
      return false;
    }
  }
  return true;
}

void RegisterDriver::init_step() {
  bool ok = false;
  if (state_ == DriverState::reset) {
    ok = reset_chip();
    if (ok) state_ = DriverState::configure;
  } else if (state_ == DriverState::configure) {
    ok = apply_configuration();
    if (ok) {
      state_ = DriverState::read;
      consecutive_read_errors_ = 0;
      next_config_check_ns_ = clock_.now_ns() + retry_.config_check_interval_ns;
      on_configured();
    }
  } else {
    return;
  }
  if (!ok) {
    ++init_attempts_;
    if (init_attempts_ >= retry_.max_init_attempts) enter_fault();
    else state_ = DriverState::reset;
  }
}

bool RegisterDriver::run_init() {
  init_attempts_ = 0;
  state_ = DriverState::reset;
  while (state_ == DriverState::reset || state_ == DriverState::configure) init_step();
  return state_ == DriverState::read;
}

void RegisterDriver::enter_fault() {
  state_ = DriverState::fault;
  ++counters_.faults;
  fault_since_ns_ = clock_.now_ns();
}

void RegisterDriver::begin_reinit() {
  ++counters_.reinits;
  init_attempts_ = 0;
  state_ = DriverState::reset;
}

void RegisterDriver::note_read_error() {
  ++counters_.read_errors;
  if (++consecutive_read_errors_ >= retry_.max_consecutive_read_errors) {
    consecutive_read_errors_ = 0;
    begin_reinit();
  }
}

void RegisterDriver::service_common(int64_t now_ns) {
  if (state_ == DriverState::fault && retry_.fault_retry_interval_ns > 0 &&
      now_ns - fault_since_ns_ >= retry_.fault_retry_interval_ns) {
    begin_reinit();
  }
  while (state_ == DriverState::reset || state_ == DriverState::configure) init_step();
  if (state_ == DriverState::read && retry_.config_check_interval_ns > 0 && now_ns >= next_config_check_ns_) {
    next_config_check_ns_ = now_ns + retry_.config_check_interval_ns;
    check_configuration();
  }
}

}  // namespace elbowcal::drivers
