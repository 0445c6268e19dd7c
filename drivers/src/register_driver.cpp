#include "elbowcal/drivers/register_driver.hpp"

#include <limits>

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

const char* check_retry_params(const DriverRetryParams& r) {
  if (r.max_init_attempts < 1 || r.max_consecutive_read_errors < 1 || r.reset_poll_limit < 1 ||
      r.probe_attempts < 1 || r.probe_attempts > 30 || r.reset_poll_interval_ns < 0 || r.probe_backoff_ns < 0 ||
      r.reinit_backoff_ns < 0 || r.watchdog_periods < 1 || r.watchdog_max_rearms < 0 ||
      r.config_check_interval_ns < 0 || r.fault_retry_interval_ns < 0) {
    return "retry parameters must be positive (attempts, polls, periods; probes at most 30) or >= 0 (intervals)";
  }
  return "";
}

StepResult RegisterDriver::probe_retry(int64_t now_ns) {
  if (++probe_tries_ >= retry_.probe_attempts) return StepResult::failed;
  ++counters_.probe_retries;
  // Bounded exponential back-off: 1, 2, 4, ... x probe_backoff_ns.
  resume_after(now_ns, retry_.probe_backoff_ns << (probe_tries_ - 1));
  return StepResult::repeat;
}

StepResult RegisterDriver::probe_step(uint8_t reg, uint8_t expected, int64_t now_ns) {
  if (check_who_am_i(reg, expected)) return StepResult::next;
  return probe_retry(now_ns);
}

StepResult RegisterDriver::poll_bit_clear_step(uint8_t reg, uint8_t bit, int64_t now_ns) {
  uint8_t value = bit;
  if (!read(reg, value)) return StepResult::failed;
  if ((value & bit) == 0) return StepResult::done;
  if (++polls_ < retry_.reset_poll_limit) {
    resume_after(now_ns, retry_.reset_poll_interval_ns);
    return StepResult::repeat;
  }
  ++counters_.reset_timeouts;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): bit 0x%02x did not self-clear after %d polls %lld us apart (read 0x%02x)",
             device_.bus_name(), device_.address(), reg, register_name_(reg), bit, retry_.reset_poll_limit,
             static_cast<long long>(retry_.reset_poll_interval_ns / 1000), value);
  return StepResult::failed;
}

bool RegisterDriver::apply_setting_now(const RegisterSetting& s) {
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
  return true;
}

bool RegisterDriver::check_setting(const RegisterSetting& s) {
  uint8_t value = 0;
  if (!read(s.reg, value)) {
    note_read_error();
    return false;
  }
  if (satisfies(s, value)) return true;
  ++counters_.config_repairs;
  error_.set("%s addr 0x%02x reg 0x%02x (%s): read 0x%02x, expected bits 0x%02x set and 0x%02x clear; "
             "reconfiguring",
             device_.bus_name(), device_.address(), s.reg, register_name_(s.reg), value, s.set_bits, s.clear_bits);
  init_attempts_ = 0;
  state_ = DriverState::configure;
  begin_steps(0);
  return false;
}

bool RegisterDriver::check_configuration() {
  if (state_ != DriverState::read) return false;
  for (const RegisterSetting& s : table_) {
    if (!check_setting(s)) return false;
  }
  return true;
}

void RegisterDriver::begin_steps(int64_t resume_at_ns) {
  step_ = 0;
  probe_tries_ = 0;
  polls_ = 0;
  resume_at_ns_ = resume_at_ns;
}

void RegisterDriver::fail_attempt(int64_t now_ns) {
  ++init_attempts_;
  if (init_attempts_ >= retry_.max_init_attempts) {
    enter_fault();
    return;
  }
  state_ = DriverState::reset;
  begin_steps(now_ns + retry_.reinit_backoff_ns);
}

void RegisterDriver::init_step(int64_t now_ns) {
  if (now_ns < resume_at_ns_) return;
  if (state_ == DriverState::reset) {
    switch (reset_step(step_, now_ns)) {
      case StepResult::next: ++step_; return;
      case StepResult::repeat: return;
      case StepResult::done:
        state_ = DriverState::configure;
        begin_steps(0);
        return;
      case StepResult::failed: fail_attempt(now_ns); return;
    }
  } else if (state_ == DriverState::configure) {
    const auto index = static_cast<std::size_t>(step_);
    if (index < table_.size()) {
      if (apply_setting_now(table_[index])) ++step_;
      else fail_attempt(now_ns);
      return;
    }
    state_ = DriverState::read;
    consecutive_read_errors_ = 0;
    check_index_ = 0;
    const int64_t slot = table_.empty() ? retry_.config_check_interval_ns
                                        : retry_.config_check_interval_ns / static_cast<int64_t>(table_.size());
    next_config_check_ns_ = clock_.now_ns() + slot;
    on_configured();
  }
}

bool RegisterDriver::run_init() {
  init_attempts_ = 0;
  state_ = DriverState::reset;
  begin_steps(boot_done_ns_);
  while (state_ == DriverState::reset || state_ == DriverState::configure) {
    const int64_t now = clock_.now_ns();
    if (now < resume_at_ns_) {
      clock_.sleep_until_ns(resume_at_ns_);
      continue;
    }
    init_step(now);
  }
  return state_ == DriverState::read;
}

int64_t RegisterDriver::next_init_step_ns() const {
  if (state_ == DriverState::reset || state_ == DriverState::configure) return resume_at_ns_;
  if (state_ == DriverState::fault && retry_.fault_retry_interval_ns > 0)
    return fault_since_ns_ + retry_.fault_retry_interval_ns;
  return std::numeric_limits<int64_t>::max();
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
  begin_steps(0);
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
  if (state_ == DriverState::reset || state_ == DriverState::configure) {
    init_step(now_ns);  // one step per call: the acquisition thread is never held for a whole reset
    return;
  }
  if (state_ == DriverState::read && retry_.config_check_interval_ns > 0 && now_ns >= next_config_check_ns_ &&
      !table_.empty()) {
    // One register per slot, so that the whole table is covered once per interval.
    next_config_check_ns_ = now_ns + retry_.config_check_interval_ns / static_cast<int64_t>(table_.size());
    const std::size_t index = check_index_;
    check_index_ = (check_index_ + 1) % table_.size();
    check_setting(table_[index]);
  }
}

}  // namespace elbowcal::drivers
