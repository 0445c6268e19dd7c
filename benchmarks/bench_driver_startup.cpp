// Figures for docs/drivers.md (issues 17 and 14), measured on the chip models, not asserted by a test:
//  1. the worst acquisition stall while a chip is re-initialised: the wall time and the bus transfers
//     of each LSM6DSO service() call, on the real clock, with the models' fault injection every 250 ms
//     (3 failed reads, a self-reset, a stuck INT1, a lost edge) for 20 s;
//  2. the time from power-up to the first paired sample on the simulated board (LSM6DSO models with
//     the documented 10 ms boot time), on a manual clock: chips ready, first sample of both IMUs,
//     first paired tick.
// Run: build/host-release/benchmarks/bench_driver_startup [seconds]
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <string>
#include <vector>

#include "elbowcal/drivers/lsm6dso.hpp"
#include "elbowcal/drivers/models/lsm6dso_model.hpp"
#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/daemon.hpp"
#include "elbowcal/hal/clock.hpp"

namespace {

using namespace elbowcal;
namespace drv = elbowcal::drivers;
namespace models = elbowcal::drivers::models;

int64_t wall_ns() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

void reinit_stall(double seconds) {
  hal::SystemClock clock;
  models::Lsm6dsoModelParams mp;
  mp.bus.bus_name = "sim:upper";
  models::Lsm6dsoModel model(clock, mp);
  drv::Lsm6dso imu(model, clock);
  imu.set_data_ready_line(&model.data_ready_line());
  if (!imu.start()) {
    std::printf("start failed: %s\n", imu.last_error());
    return;
  }
  std::vector<int64_t> init_ns;  // service() calls made while resetting or configuring
  int64_t worst_ns = 0, worst_read_ns = 0, worst_init_ns = 0;
  uint64_t worst_init_transfers = 0;
  uint64_t worst_transfers = 0;
  const int64_t end = clock.now_ns() + static_cast<int64_t>(seconds * 1e9);
  int64_t next_fault = clock.now_ns() + 250'000'000;
  int fault = 0;
  hal::EdgeEvent edge;
  while (clock.now_ns() < end) {
    if (clock.now_ns() >= next_fault) {
      switch (fault++ % 4) {
        case 0: model.fail_next_transfers(3, hal::BusStatus::nack); break;
        case 1: model.self_reset(); break;
        case 2: model.stick_data_ready(models::StuckMode::until_reset); break;
        default: model.drop_next_edge(); break;
      }
      next_fault += 250'000'000;
    }
    const int64_t due = imu.next_init_step_ns() - clock.now_ns();
    const int64_t timeout = std::max<int64_t>(0, std::min<int64_t>(20'000'000, due));
    drv::ImuReading r;
    if (model.data_ready_line().wait_edge(timeout, edge) == hal::EdgeEventSource::Wait::event) {
      const int64_t t0 = wall_ns();
      imu.on_data_ready(edge.t_ns, r);
      worst_read_ns = std::max(worst_read_ns, wall_ns() - t0);
    }
    const bool initialising = imu.state() == drv::DriverState::reset || imu.state() == drv::DriverState::configure;
    const uint64_t n0 = model.transfers();
    const int64_t t0 = wall_ns();
    imu.service();
    const int64_t dt = wall_ns() - t0;
    worst_ns = std::max(worst_ns, dt);
    worst_transfers = std::max(worst_transfers, model.transfers() - n0);
    if (initialising) {
      init_ns.push_back(dt);
      worst_init_ns = std::max(worst_init_ns, dt);
      worst_init_transfers = std::max(worst_init_transfers, model.transfers() - n0);
    }
  }
  std::sort(init_ns.begin(), init_ns.end());
  const drv::DriverCounters& c = imu.counters();
  std::printf("re-init stall (%.0f s, a fault every 250 ms, real clock, LSM6DSO model):\n", seconds);
  std::printf("  faults injected %d, re-inits %llu, config repairs %llu, watchdog re-arms %llu, state %s\n", fault,
              static_cast<unsigned long long>(c.reinits), static_cast<unsigned long long>(c.config_repairs),
              static_cast<unsigned long long>(c.watchdog_rearms), drv::to_string(imu.state()));
  if (!init_ns.empty()) {
    std::printf("  service() during re-init: %zu calls, median %.1f us, p99 %.1f us, max %.1f us\n", init_ns.size(),
                static_cast<double>(init_ns[init_ns.size() / 2]) * 1e-3,
                static_cast<double>(init_ns[init_ns.size() * 99 / 100]) * 1e-3,
                static_cast<double>(init_ns.back()) * 1e-3);
  }
  std::printf("  most bus transfers in one service(): %llu during re-init, %llu over the whole run\n",
              static_cast<unsigned long long>(worst_init_transfers), static_cast<unsigned long long>(worst_transfers));
  std::printf("  worst service() of the whole run %.1f us (host scheduling included), worst on_data_ready() %.1f us\n",
              static_cast<double>(worst_ns) * 1e-3, static_cast<double>(worst_read_ns) * 1e-3);
}

void power_up_to_first_pair() {
  using namespace elbowcal::firmware;
  Config config;
  SimulationOptions so;
  so.manual_clock = true;
  so.imu_boot_ns = models::kLsm6dsoPowerOnBootNs;
  Board board;
  std::string error;
  if (!open_simulated_board(config, so, board, error)) {
    std::printf("board: %s\n", error.c_str());
    return;
  }
  const int64_t power_up = board.clock->now_ns();  // the models are created (powered) with the board
  SharedStatus status;
  auto acq = std::make_unique<AcqRing>();
  auto out = std::make_unique<OutRing>();
  Acquisition acquisition(board.upper, board.fore, *board.clock, *acq, status);
  if (!acquisition.start_chips(error)) {
    std::printf("start: %s\n", error.c_str());
    return;
  }
  const int64_t ready = board.clock->now_ns();
  TrackerParams tp;
  tp.sample_rate_hz = kTickRate_hz;
  ElbowTracker tracker(tp);
  TickProcessor processor(PairingParams{}, tracker, *acq, *out, status);
  int64_t first_both = -1;
  for (uint64_t k = 0; k < 200; ++k) {
    const int64_t tick = board.first_tick_ns + static_cast<int64_t>(k) * kTickPeriodNs;
    while (board.clock->now_ns() < tick) {
      acquisition.step(tick - board.clock->now_ns());
      if (first_both < 0 && status.samples_upper.load() > 0 && status.samples_fore.load() > 0)
        first_both = board.clock->now_ns();
    }
    processor.on_timer(board.first_tick_ns, kTickPeriodNs, 1);
    TickRecord record;
    if (out->pop(record)) {
      std::printf("power-up to first paired sample (simulated board, LSM6DSO models with the documented %lld ms "
                  "boot time, manual clock):\n",
                  static_cast<long long>(models::kLsm6dsoPowerOnBootNs / 1'000'000));
      std::printf("  both chips configured %.1f ms, first sample of both IMUs %.1f ms, first paired tick %.1f ms "
                  "(the daemon's first tick is fixed at %.0f ms after the board opens)\n",
                  static_cast<double>(ready - power_up) * 1e-6, static_cast<double>(first_both - power_up) * 1e-6,
                  static_cast<double>(tick - power_up) * 1e-6,
                  static_cast<double>(board.first_tick_ns - power_up) * 1e-6);
      return;
    }
  }
  std::printf("no paired sample within 200 ticks\n");
}

}  // namespace

int main(int argc, char** argv) {
  const double seconds = argc > 1 ? std::atof(argv[1]) : 20.0;
  power_up_to_first_pair();
  reinit_stall(seconds > 0.0 ? seconds : 20.0);
  return 0;
}
