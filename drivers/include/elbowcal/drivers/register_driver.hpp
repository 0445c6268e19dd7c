// What every chip driver here shares: the configuration table format, the state machine, the fault
// counters, the retry parameters and error texts that name bus, address and register.
//
// State machine (one per chip), resumable as in PX4's IMU drivers: reset and configure are sequences
// of short steps (a few transfers each, never a sleep). service() runs at most one step per call and
// a step that must wait (boot time, reset bit, back-off) stores the time to resume at instead of
// sleeping, so a re-initialisation never stalls the acquisition thread. start() runs the same steps
// and sleeps between them (it runs before the threads).
//
//   reset --(user bank, WHO_AM_I ok, chip reset, reset bit self-cleared)--> configure --(one table
//     ^  \__ failure: attempt++ (max_init_attempts), retry after reinit_backoff_ns ___ entry per step)
//     |                                    |                                     --> read
//     +------- retry after fault_retry_interval_ns ---- fault <-- attempts exhausted      |
//     +---- re-init: max_consecutive_read_errors bus errors, or the data-ready watchdog ---+
//           found no edge for watchdog_max_rearms re-arms in a row
//   read --(one table entry read back per check slot finds a register changed)--> configure (repair)
#pragma once

#include <cstddef>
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
  int probe_attempts = 6;                    ///< WHO_AM_I reads per attempt (a booting chip NACKs) [count]
  int64_t probe_backoff_ns = 1'000'000;      ///< wait after the first failed probe, doubled after each [ns]
  int64_t reinit_backoff_ns = 1'000'000;     ///< wait before the next reset+configure attempt [ns]
  int max_consecutive_read_errors = 3;       ///< failed sample reads in a row before re-init [count]
  int reset_poll_limit = 20;                 ///< reads of the reset bit before giving up [count]
  int64_t reset_poll_interval_ns = 100'000;  ///< wait between those reads [ns]
  int watchdog_periods = 5;                  ///< no data-ready edge for this many sample periods:
                                             ///< re-read the outputs to release a latched line [count]
  int watchdog_max_rearms = 3;               ///< re-arms in a row without any edge before re-init [count]
  int64_t config_check_interval_ns = 1'000'000'000;  ///< the whole table is read back once per interval,
                                                     ///< one register per slot [ns]; 0: off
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
  uint64_t probe_retries = 0;        ///< WHO_AM_I probes repeated after a back-off (booting chip)
  uint64_t int1_high_at_reset = 0;   ///< the data-ready line was still high just before a reset
  uint64_t scale_mismatches = 0;     ///< |acc| at rest far from 1 g after start-up (wrong variant?)
};

/// What one step of a chip's reset sequence asks for next.
enum class StepResult : uint8_t {
  next,    ///< go on with the following step (at the resume time, if the step set one)
  repeat,  ///< run this step again (at the resume time)
  done,    ///< the chip is reset: configure
  failed,  ///< this attempt failed; error_ says why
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

  /// Read the whole table back now; on a mismatch count it, record the error and switch to
  /// configure (the repair then runs step by step in service()). Returns true when the chip matched.
  /// service() itself reads one entry per check slot (config_check_interval_ns / table size).
  bool check_configuration();
  /// Clock time the init sequence waits for before its next step (0: none) [ns].
  int64_t resume_at_ns() const { return resume_at_ns_; }
  /// When service() next has init work to do [ns]: the resume time while resetting or configuring
  /// (<= now: at once), the retry time in fault, INT64_MAX while reading. The acquisition loop
  /// shortens its wait to this so a re-initialisation finishes quickly, one short step per wake-up.
  int64_t next_init_step_ns() const;

 protected:
  RegisterDriver(hal::RegisterDevice& device, const hal::MonotonicClock& clock,
                 const DriverRetryParams& retry, const char* (*register_name)(uint8_t));
  ~RegisterDriver() = default;

  /// Runs init steps until read or fault (bounded by max_init_attempts), sleeping while a step
  /// waits; the first step waits until boot_done_ns_ (construction + the chip's boot time: the
  /// driver is built when the board powers up or the daemon starts, the earliest time known).
  bool run_init();
  /// One step of reset/configure if its resume time has come; updates state_. Never sleeps.
  void init_step(int64_t now_ns);
  /// Chip-specific: step `step` (0, 1, ...) of the reset sequence. At most a few transfers, no
  /// waiting: a step that must wait calls resume_after() and returns next or repeat.
  virtual StepResult reset_step(int step, int64_t now_ns) = 0;
  /// The next step runs no earlier than now_ns + wait_ns.
  void resume_after(int64_t now_ns, int64_t wait_ns) { resume_at_ns_ = now_ns + wait_ns; }
  /// The WHO_AM_I probe with bounded back-off: next when it matches; repeat after probe_backoff_ns
  /// (doubled each time) while probe_attempts last; then failed.
  StepResult probe_step(uint8_t reg, uint8_t expected, int64_t now_ns);
  /// A probe-phase transfer failed (e.g. the bank select NACKed while booting): back off or fail.
  StepResult probe_retry(int64_t now_ns);
  /// One poll of a self-clearing bit: done when clear, repeat after reset_poll_interval_ns, failed
  /// (reset_timeouts++) after reset_poll_limit polls.
  StepResult poll_bit_clear_step(uint8_t reg, uint8_t bit, int64_t now_ns);
  /// Called after the table was written and verified (e.g. to discard a stale sample).
  virtual void on_configured() {}

  bool write(uint8_t reg, uint8_t value);
  bool read(uint8_t reg, uint8_t& value);
  /// Burst read at reg; address_flags (chip auto-increment bits) are OR-ed into the sub-address
  /// but not shown in messages.
  bool read_burst(uint8_t reg, std::span<uint8_t> out, uint8_t address_flags = 0);
  /// Read, modify, write and read back one table entry.
  bool apply_setting_now(const RegisterSetting& s);
  /// Read one table entry back: true when it matches; a mismatch starts the repair.
  bool check_setting(const RegisterSetting& s);
  /// Read the identity register; a mismatch records "read 0x.., expected 0x..".
  bool check_who_am_i(uint8_t reg, uint8_t expected);
  void enter_fault();
  void fail_attempt(int64_t now_ns);
  void begin_steps(int64_t resume_at_ns);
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
  std::size_t check_index_ = 0;   ///< the table entry the next check slot reads
  int64_t boot_done_ns_ = 0;      ///< no access before (construction + boot time) [ns]
  int step_ = 0;                  ///< reset: step index; configure: table index
  int64_t resume_at_ns_ = 0;      ///< the next step runs no earlier [ns]
  int probe_tries_ = 0;           ///< failed probes in this attempt
  int polls_ = 0;                 ///< reset-bit polls in this attempt
};

/// Shared check of the retry parameters ("" when valid, else the reason).
const char* check_retry_params(const DriverRetryParams& r);

}  // namespace elbowcal::drivers
