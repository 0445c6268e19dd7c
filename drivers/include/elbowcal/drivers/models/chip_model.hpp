// Register-level chip emulation shared by the chip models (Zephyr sensor-emulator style): a register
// array behind hal::RegisterDevice, a sample schedule at the configured output data rate in the
// model's own clock (drift in ppm against the host clock), a data-ready line with edge timestamps,
// bus fault injection and a log of every register write for the tests.
//
// Time: the model reads the injected hal::MonotonicClock (real, scaled or manual) and catches up
// lazily on every access: each elapsed sample instant t_k = anchor + k * period / (1 + drift) produces
// one sample, stamped t_k. Single-threaded: the thread that uses the bus also uses the line.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <limits>
#include <span>

#include "elbowcal/hal/bus.hpp"
#include "elbowcal/hal/error.hpp"
#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::drivers::models {

/// Where and how the model sits on its simulated bus.
struct ModelBusParams {
  const char* bus_name = "sim";           ///< shown in driver messages, e.g. "sim:upper"
  uint8_t address = 0x00;                 ///< I2C 7-bit address or SPI chip select
  hal::BusKind bus_kind = hal::BusKind::i2c;  ///< which sub-address conventions are emulated
  double drift_ppm = 0.0;                 ///< chip clock rate error: +50 = samples 50 ppm fast [ppm]
};

/// How a stuck data-ready line behaves.
enum class StuckMode : uint8_t {
  until_reset,  ///< held high until the chip's software reset (a hung interrupt latch)
  permanent,    ///< held high until clear_data_ready_stuck()
};

class ChipModel : public hal::RegisterDevice {
 public:
  static constexpr std::size_t kRegisterCount = 128;
  static constexpr std::size_t kEdgeQueueCapacity = 16;  ///< like the kernel's per-line event FIFO
  static constexpr std::size_t kWriteLogCapacity = 512;

  struct Write {
    uint8_t reg;    ///< sub-address as sent (flags stripped)
    uint8_t value;  ///< value written
    int64_t t_ns;   ///< clock time of the write [ns]
  };

  ChipModel(const ChipModel&) = delete;
  ChipModel& operator=(const ChipModel&) = delete;

  // hal::RegisterDevice
  hal::BusStatus write_register(uint8_t reg, uint8_t value) override;
  hal::BusStatus read_registers(uint8_t reg, std::span<uint8_t> out) override;
  const char* bus_name() const override { return bus_.bus_name; }
  uint8_t address() const override { return bus_.address; }
  hal::BusKind kind() const override { return bus_.bus_kind; }
  const char* last_error() const override { return error_.c_str(); }

  /// The data-ready line (LSM6DSO INT1, LIS3MDL DRDY) as the firmware sees it.
  hal::EdgeEventSource& data_ready_line() { return line_; }

  // --- fault injection ---
  /// The next `count` transfers (reads or writes) fail with `status` (nack or io_error) and have
  /// no effect on the chip.
  void fail_next_transfers(int count, hal::BusStatus status = hal::BusStatus::nack);
  /// Hold the data-ready line high: no more edges until released (see StuckMode).
  void stick_data_ready(StuckMode mode = StuckMode::until_reset);
  void clear_data_ready_stuck() { stuck_ = false; }
  /// Lose the next rising edge (as a missed interrupt): the latched line then stays high and stalls
  /// until the outputs are read.
  void drop_next_edge() { drop_next_edge_ = true; }
  /// The chip resets itself now (brown-out, ESD): all registers back to their power-on values.
  void self_reset();
  void set_drift_ppm(double drift_ppm);

  // --- inspection (tests) ---
  uint8_t peek(uint8_t reg) const { return regs_[reg & 0x7F]; }
  std::span<const Write> writes() const { return {write_log_.data(), write_count_}; }
  void clear_writes() { write_count_ = 0; }
  uint64_t transfers() const { return transfers_; }
  uint64_t samples_generated() const { return samples_; }
  uint64_t edges_generated() const { return edges_; }
  uint64_t edges_dropped() const { return line_dropped_; }
  /// Output data rate of the current configuration in the chip's clock [Hz] (0: powered down).
  double configured_odr_hz() const { return odr_hz_; }
  /// Time of the next sample [ns] (INT64_MAX when powered down).
  int64_t next_sample_ns() const;
  const hal::MonotonicClock& clock() const { return clock_; }

 protected:
  ChipModel(const hal::MonotonicClock& clock, const ModelBusParams& bus);
  virtual ~ChipModel() = default;

  // --- chip-specific behaviour ---
  /// Power-on register values.
  virtual void load_defaults() = 0;
  /// A write that passed the bus (register already known writable by writable()).
  virtual void on_write(uint8_t reg, uint8_t value) = 0;
  virtual bool writable(uint8_t reg) const = 0;
  /// Register value as read, with side effects (e.g. clearing data-available flags).
  virtual uint8_t on_read(uint8_t reg) = 0;
  /// Called after each read transaction (BDU bookkeeping).
  virtual void on_read_done() {}
  /// Translate the sub-address byte into the first register and whether the address increments.
  /// false: invalid sub-address.
  virtual bool decode_address(uint8_t sub_address, uint8_t& first, bool& increment) const = 0;
  /// Produce one sample for the instant t_ns.
  virtual void generate_sample(int64_t t_ns) = 0;
  /// Level of the data-ready output from the registers (before the stuck fault).
  virtual bool data_ready_level() const = 0;
  /// Pulsed mode: every sample gives an edge even if the line was already high.
  virtual bool data_ready_pulsed() const { return false; }
  /// Timed chip events (reset bit self-clearing) up to now.
  virtual void on_time(int64_t /*now_ns*/) {}
  /// nullptr while the chip answers on its bus; otherwise why it does not (booting, I3C-only mode).
  /// I2C: every transfer is not acknowledged; SPI (no acknowledge): reads return 0x00, writes are lost.
  virtual const char* unresponsive_reason(int64_t /*now_ns*/) const { return nullptr; }

  /// The chip's ODR changed (0 = power down): restart the sample schedule at now.
  void set_odr(double odr_hz);
  /// Bring the model up to clock.now_ns().
  void advance();
  /// Re-evaluate the data-ready level; a low->high transition at t_ns (or, in pulsed mode, a new
  /// sample) queues an edge.
  void update_line(int64_t t_ns, bool new_sample);
  /// Auto-increment: the register after `reg` (chips may wrap inside a block).
  virtual uint8_t next_address(uint8_t reg) const { return static_cast<uint8_t>((reg + 1) & 0x7F); }
  /// Called by the chips' software reset (releases an until_reset stuck line).
  void on_software_reset();
  /// The data-ready pin's level as the board sees it now (including a stuck line).
  bool pin_high() const { return line_level_ || stuck_; }
  void full_reset();

  const hal::MonotonicClock& clock_;
  ModelBusParams bus_;
  std::array<uint8_t, kRegisterCount> regs_{};

 private:
  class Line final : public hal::EdgeEventSource {
   public:
    explicit Line(ChipModel& model) : model_(model) {}
    Wait wait_edge(int64_t timeout_ns, hal::EdgeEvent& event) override;
    bool level() override;
    uint64_t dropped_events() const override { return model_.line_dropped_; }
    int64_t next_edge_ns() const override;
    const char* name() const override { return model_.line_name_; }
    const char* last_error() const override { return ""; }

   private:
    ChipModel& model_;
  };

  bool pop_edge(hal::EdgeEvent& event);
  hal::BusStatus injected_failure();
  /// The chip does not answer (see unresponsive_reason): the transfer's status.
  hal::BusStatus unresponsive(const char* why, std::span<uint8_t> read_out);

  Line line_;
  char line_name_[64] = {};
  hal::ErrorText error_;
  // Sample schedule.
  double odr_hz_ = 0.0;
  double period_host_ns_ = 0.0;
  int64_t anchor_ns_ = 0;
  uint64_t tick_ = 0;  ///< samples since the anchor
  // Line.
  bool line_level_ = false;
  bool stuck_ = false;
  StuckMode stuck_mode_ = StuckMode::until_reset;
  bool drop_next_edge_ = false;
  std::array<hal::EdgeEvent, kEdgeQueueCapacity> queue_{};
  std::size_t queue_head_ = 0;
  std::size_t queue_size_ = 0;
  uint64_t line_dropped_ = 0;
  // Faults.
  int fail_count_ = 0;
  hal::BusStatus fail_status_ = hal::BusStatus::nack;
  // Statistics.
  std::array<Write, kWriteLogCapacity> write_log_{};
  std::size_t write_count_ = 0;
  uint64_t transfers_ = 0;
  uint64_t samples_ = 0;
  uint64_t edges_ = 0;
};

}  // namespace elbowcal::drivers::models
