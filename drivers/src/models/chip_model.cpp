#include "elbowcal/drivers/models/chip_model.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace elbowcal::drivers::models {

ChipModel::ChipModel(const hal::MonotonicClock& clock, const ModelBusParams& bus)
    : clock_(clock), bus_(bus), line_(*this) {
  std::snprintf(line_name_, sizeof line_name_, "%s data-ready", bus_.bus_name);
  anchor_ns_ = clock_.now_ns();
}

hal::BusStatus ChipModel::injected_failure() {
  if (fail_count_ <= 0) return hal::BusStatus::ok;
  --fail_count_;
  // The texts errno would give on i2c-dev (EREMOTEIO / EIO).
  error_.set("%s", fail_status_ == hal::BusStatus::nack ? "Remote I/O error (injected NACK)"
                                                        : "Input/output error (injected EIO)");
  return fail_status_;
}

hal::BusStatus ChipModel::unresponsive(const char* why, std::span<uint8_t> read_out) {
  if (bus_.bus_kind == hal::BusKind::spi) {
    // SPI has no acknowledge: MISO stays low, a write goes nowhere.
    for (uint8_t& b : read_out) b = 0x00;
    error_.clear();
    return hal::BusStatus::ok;
  }
  error_.set("Remote I/O error (no acknowledge: %s)", why);
  return hal::BusStatus::nack;
}

hal::BusStatus ChipModel::write_register(uint8_t reg, uint8_t value) {
  advance();
  ++transfers_;
  if (const hal::BusStatus f = injected_failure(); f != hal::BusStatus::ok) return f;
  if (const char* why = unresponsive_reason(clock_.now_ns())) return unresponsive(why, {});
  error_.clear();
  uint8_t first = 0;
  bool increment = false;
  if (!decode_address(reg, first, increment)) {
    error_.set("sub-address 0x%02x not valid on this chip", reg);
    return hal::BusStatus::invalid;
  }
  const int64_t now = clock_.now_ns();
  if (write_count_ < kWriteLogCapacity) write_log_[write_count_++] = Write{first, value, now};
  if (writable(first)) on_write(first, value);
  update_line(now, false);
  return hal::BusStatus::ok;
}

hal::BusStatus ChipModel::read_registers(uint8_t reg, std::span<uint8_t> out) {
  advance();
  ++transfers_;
  if (const hal::BusStatus f = injected_failure(); f != hal::BusStatus::ok) return f;
  if (const char* why = unresponsive_reason(clock_.now_ns())) return unresponsive(why, out);
  error_.clear();
  uint8_t address = 0;
  bool increment = false;
  if (out.empty() || out.size() > kMaxBurst || !decode_address(reg, address, increment)) {
    error_.set("read of %zu bytes at sub-address 0x%02x not valid on this chip", out.size(), reg);
    return hal::BusStatus::invalid;
  }
  for (uint8_t& byte : out) {
    byte = on_read(address);
    if (increment) address = next_address(address);
  }
  on_read_done();
  update_line(clock_.now_ns(), false);
  return hal::BusStatus::ok;
}

void ChipModel::fail_next_transfers(int count, hal::BusStatus status) {
  fail_count_ = std::max(count, 0);
  fail_status_ = status == hal::BusStatus::ok ? hal::BusStatus::nack : status;
}

void ChipModel::stick_data_ready(StuckMode mode) {
  advance();
  stuck_ = true;
  stuck_mode_ = mode;
  update_line(clock_.now_ns(), false);
}

void ChipModel::self_reset() {
  advance();
  full_reset();
  on_software_reset();
  update_line(clock_.now_ns(), false);
}

void ChipModel::set_drift_ppm(double drift_ppm) {
  advance();
  bus_.drift_ppm = drift_ppm;
  const double odr = odr_hz_;
  odr_hz_ = -1.0;  // force a restart of the schedule with the new period
  set_odr(odr);
}

int64_t ChipModel::next_sample_ns() const {
  if (odr_hz_ <= 0.0) return std::numeric_limits<int64_t>::max();
  // From the anchor, not by accumulation, so rounding does not drift.
  return anchor_ns_ + static_cast<int64_t>(std::llround(static_cast<double>(tick_ + 1) * period_host_ns_));
}

void ChipModel::set_odr(double odr_hz) {
  if (odr_hz == odr_hz_) return;
  odr_hz_ = odr_hz;
  anchor_ns_ = clock_.now_ns();
  tick_ = 0;
  period_host_ns_ = odr_hz > 0.0 ? 1e9 / (odr_hz * (1.0 + bus_.drift_ppm * 1e-6)) : 0.0;
}

void ChipModel::advance() {
  const int64_t now = clock_.now_ns();
  on_time(now);
  while (odr_hz_ > 0.0) {
    const int64_t t = next_sample_ns();
    if (t > now) break;
    ++tick_;
    ++samples_;
    generate_sample(t);
    update_line(t, true);
  }
}

void ChipModel::update_line(int64_t t_ns, bool new_sample) {
  const bool level = stuck_ || data_ready_level();
  bool edge = false;
  if (data_ready_pulsed() && !stuck_) {
    edge = new_sample && level;  // a short pulse per sample; the line is low in between
    line_level_ = false;
  } else {
    edge = level && !line_level_;
    line_level_ = level;
  }
  if (!edge) return;
  ++edges_;
  if (drop_next_edge_) {
    drop_next_edge_ = false;
    return;
  }
  if (queue_size_ == kEdgeQueueCapacity) {
    ++line_dropped_;  // the kernel FIFO overflowed: the event is lost
    return;
  }
  queue_[(queue_head_ + queue_size_) % kEdgeQueueCapacity] = hal::EdgeEvent{t_ns, true};
  ++queue_size_;
}

bool ChipModel::pop_edge(hal::EdgeEvent& event) {
  if (queue_size_ == 0) return false;
  event = queue_[queue_head_];
  queue_head_ = (queue_head_ + 1) % kEdgeQueueCapacity;
  --queue_size_;
  return true;
}

void ChipModel::on_software_reset() {
  if (stuck_ && stuck_mode_ == StuckMode::until_reset) stuck_ = false;
}

void ChipModel::full_reset() {
  regs_.fill(0);
  load_defaults();
}

hal::EdgeEventSource::Wait ChipModel::Line::wait_edge(int64_t timeout_ns, hal::EdgeEvent& event) {
  const int64_t deadline = model_.clock_.now_ns() + std::max<int64_t>(timeout_ns, 0);
  for (;;) {
    model_.advance();
    if (model_.pop_edge(event)) return Wait::event;
    const int64_t now = model_.clock_.now_ns();
    if (now >= deadline) return Wait::timeout;
    model_.clock_.sleep_until_ns(std::min(model_.next_sample_ns(), deadline));
  }
}

bool ChipModel::Line::level() {
  model_.advance();
  return model_.line_level_ || model_.stuck_;
}

int64_t ChipModel::Line::next_edge_ns() const {
  if (model_.queue_size_ > 0) return model_.queue_[model_.queue_head_].t_ns;
  return model_.next_sample_ns();
}

}  // namespace elbowcal::drivers::models
