// elbowd --check-mounting on a board (real or simulated): one thread, no tracker.
#include <string>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/mount_check.hpp"
#include "elbowcal/hal/gpio.hpp"

namespace elbowcal::firmware {

namespace {

bool start(ImuHardware& h, std::FILE* out) {
  h.imu->set_data_ready_line(h.data_ready);
  if (!h.imu->start()) {
    std::fprintf(out, "check-mounting: %s LSM6DSO: %s\n", h.label, h.imu->last_error());
    return false;
  }
  if (h.mag && !h.mag->start()) {
    std::fprintf(out, "check-mounting: %s LIS3MDL: %s\n", h.label, h.mag->last_error());
    return false;
  }
  return true;
}

}  // namespace

int run_mount_check(Board& board, double duration_s, std::FILE* out, MountCheckResult* results) {
  ImuHardware* imus[2] = {&board.upper, &board.fore};
  for (ImuHardware* h : imus) {
    if (!h->imu || !h->data_ready || !start(*h, out)) return 1;
  }
  std::fprintf(out,
               "check-mounting: for the next %.0f s hold the board still for 2 s, then turn it slowly (about 90 deg "
               "in 2 s) about each of its three axes in turn, pausing still for 2 s between turns\n",
               duration_s);
  MountCheck checks[2] = {MountCheck(board.upper.imu_mount, board.upper.mag_mount),
                          MountCheck(board.fore.imu_mount, board.fore.mag_mount)};
  Vec3 held_mag[2] = {Vec3::Zero(), Vec3::Zero()};
  bool have_mag[2] = {false, false};
  const hal::MonotonicClock& clock = *board.clock;
  const int64_t end = clock.now_ns() + static_cast<int64_t>(duration_s * 1e9);
  hal::EdgeEventSource* lines[2] = {board.upper.data_ready, board.fore.data_ready};
  while (clock.now_ns() < end) {
    std::size_t which = 0;
    hal::EdgeEvent event;
    const auto w = hal::wait_any_edge(std::span<hal::EdgeEventSource* const>(lines, 2), clock, 20'000'000, which,
                                      event);
    if (w == hal::EdgeEventSource::Wait::event && which < 2) {
      ImuHardware& h = *imus[which];
      drivers::ImuReading r;
      if (h.imu->on_data_ready(event.t_ns, r) == drivers::ReadStatus::sample) {
        MountSample s{r.t_ns, r.gyr_rad_s, r.acc_m_s2, Vec3::Zero(), false};
        if (h.mag) {
          drivers::MagReading m;
          if (h.mag->poll(clock.now_ns(), m) == drivers::ReadStatus::sample) {
            held_mag[which] = m.field_uT;
            have_mag[which] = true;
          }
          s.mag_uT = held_mag[which];
          s.has_mag = have_mag[which];
        }
        if (!h.mag || s.has_mag) checks[which].add(s);
      }
    }
    for (ImuHardware* h : imus) {
      h->imu->service();
      if (h->mag) h->mag->service();
    }
  }
  bool all_agree = true;
  for (int i = 0; i < 2; ++i) {
    const MountCheckResult r = checks[i].evaluate();
    if (results != nullptr) results[i] = r;
    std::fputs(format_mount_report(imus[i]->label, r, imus[i]->mag_mount).c_str(), out);
    all_agree = all_agree && r.accel.agrees && (!r.have_mag || r.mag.agrees);
  }
  std::fprintf(out, "check-mounting: %s\n", all_agree ? "all chips agree with their gyro"
                                                      : "not all chips agree (or too little rotation): see above");
  return all_agree ? 0 : 1;
}

}  // namespace elbowcal::firmware
