// Nothing on elbowd's real-time path allocates: a counting global operator new around N ticks of
// the TickProcessor (ring drain, pairing, ElbowTracker::tick, hand-over) and N acquisition steps
// (wait_any_edge, LSM6DSO/LIS3MDL burst reads through the drivers on the chip models, ring push).
#include <gtest/gtest.h>

#include <atomic>
#include <cstdlib>
#include <new>

#include "elbowcal/firmware/board.hpp"
#include "elbowcal/firmware/daemon.hpp"

namespace {
std::atomic<bool> g_counting{false};
std::atomic<uint64_t> g_allocations{0};
// Out of line so GCC does not pair the free() with the new-expression it inlined
// (-Wmismatched-new-delete false positive at -O2).
__attribute__((noinline)) void release(void* p) noexcept { std::free(p); }
}  // namespace

void* operator new(std::size_t size) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size == 0 ? 1 : size)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size) { return operator new(size); }
void* operator new(std::size_t size, std::align_val_t align) {
  if (g_counting.load(std::memory_order_relaxed)) g_allocations.fetch_add(1, std::memory_order_relaxed);
  const std::size_t a = static_cast<std::size_t>(align);
  if (void* p = std::aligned_alloc(a, (size + a - 1) / a * a)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t size, std::align_val_t align) { return operator new(size, align); }
void operator delete(void* p) noexcept { release(p); }
void operator delete[](void* p) noexcept { release(p); }
void operator delete(void* p, std::size_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t) noexcept { release(p); }
void operator delete(void* p, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::align_val_t) noexcept { release(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { release(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { release(p); }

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
  g_allocations = 0;
  g_counting = true;
  auto* p = new int(3);
  g_counting = false;
  delete p;
  EXPECT_EQ(g_allocations.load(), 1u);  // the counter works, so a zero below means something
}

TEST(FirmwareTickAlloc, NoAllocationOverThousandsOfTicks) {
  for (bool mag : {false, true}) {
    for (uint64_t seed : {1u, 2u, 3u}) {
      Rig rig(seed, mag);
      ASSERT_TRUE(rig.ok);
      uint64_t k = 0;
      for (; k < 500; ++k) rig.run_tick(k);  // warm-up: the zero pose, the first motion
      g_allocations = 0;
      g_counting = true;
      for (; k < 3000; ++k) rig.run_tick(k);  // 25 s: rest, zeroing, motion, calibration
      g_counting = false;
      EXPECT_EQ(g_allocations.load(), 0u) << "seed " << seed << " mag " << mag;
      EXPECT_GT(rig.records, 2900u);
      EXPECT_EQ(rig.status.acq_dropped.load(), 0u);
    }
  }
}

}  // namespace
