// Nothing on elbowd's real-time path allocates: a counting global operator new around N ticks of
// the TickProcessor (ring drain, pairing, ElbowTracker::tick, hand-over) and N acquisition steps
// (wait_any_edge, LSM6DSO/LIS3MDL burst reads through the drivers on the chip models, ring push).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/daemon.hpp"
#include "counting_operator_new.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::firmware;

struct Rig {
  explicit Rig(uint64_t seed, bool mag) {
    config.upper.mag_enabled = mag;
    config.fore.mag_enabled = mag;
    SimulationOptions so;
    so.seed = seed;
    so.manual_clock = true;
    std::string error;
    ok = open_simulated_board(config, so, board, error);
    EXPECT_TRUE(ok) << error;
    acquisition = std::make_unique<Acquisition>(board.upper, board.fore, *board.clock, *acq, status);
    ok = ok && acquisition->start_chips(error);
    EXPECT_TRUE(ok) << error;
    TrackerParams tp;
    tp.sample_rate_hz = kTickRate_hz;
    tracker = std::make_unique<ElbowTracker>(tp);
    PairingParams pp;
    processor = std::make_unique<TickProcessor>(pp, *tracker, *acq, *out, status);
  }
  /// Runs acquisition up to the tick time, then the tick; drains the output ring (the writer's job).
  void run_tick(uint64_t k) {
    const int64_t tick_ns = board.first_tick_ns + static_cast<int64_t>(k) * kTickPeriodNs;
    while (board.clock->now_ns() < tick_ns) acquisition->step(tick_ns - board.clock->now_ns());
    processor->on_timer(board.first_tick_ns, kTickPeriodNs, 1);
    TickRecord r;
    while (out->pop(r)) ++records;
  }
  Config config;
  Board board;
  bool ok = false;
  SharedStatus status;
  std::unique_ptr<AcqRing> acq = std::make_unique<AcqRing>();
  std::unique_ptr<OutRing> out = std::make_unique<OutRing>();
  std::unique_ptr<Acquisition> acquisition;
  std::unique_ptr<ElbowTracker> tracker;
  std::unique_ptr<TickProcessor> processor;
  uint64_t records = 0;
};

TEST(FirmwareTickAlloc, CountingOperatorNewSeesAllocationsAtAll) {
  const elbowcal::test::AllocationCounter allocations;
  auto* p = new int(3);
  const uint64_t counted = allocations.count();
  delete p;
  EXPECT_EQ(counted, 1u);  // the counter works, so a zero below means something
}

TEST(FirmwareTickAlloc, NoAllocationOverThousandsOfTicks) {
  for (bool mag : {false, true}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      Rig rig(seed, mag);
      ASSERT_TRUE(rig.ok);
      uint64_t k = 0;
      for (; k < 500; ++k) rig.run_tick(k);  // warm-up: the zero pose, the first motion
      const elbowcal::test::AllocationCounter allocations;
      for (; k < 3000; ++k) rig.run_tick(k);  // 25 s: rest, zeroing, motion, calibration
      const uint64_t counted = allocations.count();
      EXPECT_EQ(counted, 0u) << "seed " << seed << " mag " << mag;
      EXPECT_GT(rig.records, 2900u);
      EXPECT_EQ(rig.status.acq_dropped.load(), 0u);
    }
  }
}

}  // namespace
