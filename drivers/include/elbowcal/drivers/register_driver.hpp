// What every chip driver here shares: the configuration table format, the state machine, the fault
// counters, the retry parameters and error texts that name bus, address and register.
//
// State machine (one per chip):
//
//   reset --(WHO_AM_I ok, reset bit self-cleared)--> configure --(table written + read back)--> read
//     ^  \__ failure: attempt++ (max_init_attempts) __________________________________/  |
//     |                                    |                                              |
//     |                                    v                                              |
//     +------- retry after fault_retry_interval_ns ---- fault <-- attempts exhausted      |
//     +---- re-init: max_consecutive_read_errors bus errors, or the data-ready watchdog ---+
//           found no edge for watchdog_max_rearms re-arms in a row
//   read --(periodic check_configuration() finds a register changed)--> configure (repair)
#pragma once

#include <cstdint>
#include <span>

#include "elbowcal/hal/bus.hpp"
#include "elbowcal/hal/error.hpp"
#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::drivers {

/// One configuration entry: after configure, (value & set_bits) == set_bits and
/// (value & clear_bits) == 0. Bits in neither mask are left as read.
struct RegisterSetting {
  uint8_t reg;
  uint8_t set_bits;
  uint8_t clear_bits;
};

/// The value to write given the current one.
constexpr uint8_t apply_setting(const RegisterSetting& s, uint8_t current) {
  return static_cast<uint8_t>((current | s.set_bits) & static_cast<uint8_t>(~s.clear_bits));
}
/// True when `value` satisfies the setting.
constexpr bool satisfies(const RegisterSetting& s, uint8_t value) {
  return (value & s.set_bits) == s.set_bits && (value & s.clear_bits) == 0;
}

enum class DriverState : uint8_t {
  reset,      ///< probe WHO_AM_I, software reset, wait until it self-clears
  configure,  ///< write the configuration table and read it back
  read,       ///< streaming samples
  fault,      ///< init attempts exhausted; waits fault_retry_interval_ns, then retries
};
const char* to_string(DriverState s);

/// Result of a sample read.
enum class ReadStatus : uint8_t {
  sample,     ///< `out` holds a new sample
  no_data,    ///< polled: the chip has no new sample yet
  not_ready,  ///< driver not in read state (initialising or fault); nothing read
  error,      ///< the transfer failed; counted; re-init after repeated errors
};
const char* to_string(ReadStatus s);

/// Bounded retries and the watchdogs. Times are in the driver's clock.
struct DriverRetryParams {
  int max_init_attempts = 3;                 ///< reset+configure attempts before fault [count]
  int max_consecutive_read_errors = 3;       ///< failed sample reads in a row before re-init [count]
  int reset_poll_limit = 20;                 ///< reads of the reset bit before giving up [count]
  int64_t reset_poll_interval_ns = 100'000;  ///< wait between those reads [ns]
  int watchdog_periods = 5;                  ///< no data-ready edge for this many sample periods:
                                             ///< re-read the outputs to release a latched line [count]
  int watchdog_max_rearms = 3;               ///< re-arms in a row without any edge before re-init [count]
  int64_t config_check_interval_ns = 1'000'000'000;  ///< periodic read-back of the table [ns]; 0: off
  int64_t fault_retry_interval_ns = 1'000'000'000;   ///< retry from fault after [ns]; 0: stay in fault
};

/// Monotonic counters; never reset by the driver.
struct DriverCounters {
  uint64_t samples = 0;              ///< samples delivered
  uint64_t bus_errors = 0;           ///< failed transfers (any register)
  uint64_t read_errors = 0;          ///< failed sample reads
  uint64_t who_am_i_mismatches = 0;  ///< WHO_AM_I read a wrong value
  uint64_t reset_timeouts = 0;       ///< the reset bit did not self-clear in time
  uint64_t config_verify_failures = 0;  ///< read-back after writing the table mismatched
  uint64_t config_repairs = 0;       ///< periodic check found a changed register and reconfigured
  uint64_t reinits = 0;              ///< resets after start() (read errors, watchdog, fault retry)
  uint64_t watchdog_rearms = 0;      ///< outputs re-read because no edge came (stalled latched line)
  uint64_t saturated_samples = 0;    ///< samples with an axis at the int16 limit
  uint64_t faults = 0;               ///< entries into the fault state
};

/// Shared machinery; the chip classes supply the reset, the table and the sample decoding.
class RegisterDriver {
 public:
  RegisterDriver(const RegisterDriver&) = delete;
  RegisterDriver& operator=(const RegisterDriver&) = delete;

  DriverState state() const { return state_; }
  const DriverCounters& counters() const { return counters_; }
  /// The most recent error ("" if none yet), e.g.
  /// "/dev/i2c-1 addr 0x6a reg 0x0f (WHO_AM_I): read 0x00, expected 0x6c". Kept after recovery.
  const char* last_error() const { return error_.c_str(); }
  /// The configuration table this driver applies and checks.
  std::span<const RegisterSetting> configuration() const { return table_; }
  hal::RegisterDevice& device() { return device_; }

  /// Read the table back now; on a mismatch count it, record the error and re-apply the table
  /// (state configure -> read). Returns true when the chip matched. Called from service() every
  /// config_check_interval_ns.
  bool check_configuration();

 protected:
  RegisterDriver(hal::RegisterDevice& device, const hal::MonotonicClock& clock,
                 const DriverRetryParams& retry, const char* (*register_name)(uint8_t));
  ~RegisterDriver() = default;

  /// Runs init steps until read or fault (bounded by max_init_attempts).
  bool run_init();
  /// One step of reset/configure; updates state_.
  void init_step();
  /// Chip-specific: probe + reset + wait. Returns false with error_ set.
  virtual bool reset_chip() = 0;
  /// Called after the table was written and verified (e.g. to discard a stale sample).
  virtual void on_configured() {}

  bool write(uint8_t reg, uint8_t value);
  bool read(uint8_t reg, uint8_t& value);
  /// Burst read at reg; address_flags (chip auto-increment bits) are OR-ed into the sub-address
  /// but not shown in messages.
  bool read_burst(uint8_t reg, std::span<uint8_t> out, uint8_t address_flags = 0);
  bool apply_configuration();
  /// Read the identity register; a mismatch records "read 0x.., expected 0x..".
  bool check_who_am_i(uint8_t reg, uint8_t expected);
  /// Poll reg until (value & bit) == 0, at most reset_poll_limit times.
  bool wait_bit_clear(uint8_t reg, uint8_t bit);
  void enter_fault();
  void begin_reinit();
  /// A failed sample read: count, re-init after max_consecutive_read_errors.
  void note_read_error();
  void note_read_ok() { consecutive_read_errors_ = 0; }
  /// Fault retry and periodic configuration check; call from the chip's service().
  void service_common(int64_t now_ns);

  hal::RegisterDevice& device_;
  const hal::MonotonicClock& clock_;
  DriverRetryParams retry_;
  const char* (*register_name_)(uint8_t);
  std::span<const RegisterSetting> table_;
  DriverState state_ = DriverState::reset;
  DriverCounters counters_;
  hal::ErrorText error_;
  int init_attempts_ = 0;
  int consecutive_read_errors_ = 0;
  int64_t fault_since_ns_ = 0;
  int64_t next_config_check_ns_ = 0;
};

}  // namespace elbowcal::drivers
