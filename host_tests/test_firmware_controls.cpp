// The zero-pose button's debouncer and the status LED's blink patterns.
#include <gtest/gtest.h>

#include <random>

#include "elbowcal/firmware/controls.hpp"

namespace {

using namespace elbowcal;
using namespace elbowcal::firmware;

constexpr int64_t kMs = 1'000'000;

TEST(FirmwareControls, BouncyPressCountsOnce) {
  std::mt19937 rng(5);
  for (int trial = 0; trial < 20; ++trial) {
    Debouncer d({30 * kMs});
    int presses = 0;
    int64_t t = 0;
    // Idle, then a press that bounces for up to 8 ms, held 200 ms, then a bouncy release.
    for (; t < 100 * kMs; t += kMs) presses += d.update(false, t);
    const int64_t bounce_end = t + static_cast<int64_t>(rng() % 8 + 1) * kMs;
    for (; t < bounce_end; t += 500'000) presses += d.update((rng() & 1) != 0, t);
    for (const int64_t end = t + 200 * kMs; t < end; t += kMs) presses += d.update(true, t);
    EXPECT_TRUE(d.pressed());
    for (const int64_t end = t + 6 * kMs; t < end; t += 500'000) presses += d.update((rng() & 1) != 0, t);
    for (const int64_t end = t + 100 * kMs; t < end; t += kMs) presses += d.update(false, t);
    EXPECT_FALSE(d.pressed());
    EXPECT_EQ(presses, 1) << "trial " << trial;
  }
}

TEST(FirmwareControls, ShortGlitchIsIgnored) {
  Debouncer d({30 * kMs});
  int presses = 0;
  int64_t t = 0;
  for (; t < 50 * kMs; t += kMs) presses += d.update(false, t);
  for (const int64_t end = t + 20 * kMs; t < end; t += kMs) presses += d.update(true, t);  // 20 ms < 30 ms
  for (const int64_t end = t + 100 * kMs; t < end; t += kMs) presses += d.update(false, t);
  EXPECT_EQ(presses, 0);
}

TEST(FirmwareControls, TwoSeparatePressesCountTwice) {
  Debouncer d({30 * kMs});
  int presses = 0;
  int64_t t = 0;
  for (int p = 0; p < 2; ++p) {
    for (const int64_t end = t + 100 * kMs; t < end; t += kMs) presses += d.update(false, t);
    for (const int64_t end = t + 100 * kMs; t < end; t += kMs) presses += d.update(true, t);
  }
  EXPECT_EQ(presses, 2);
}

double duty(LedMode mode, int64_t period_ns) {
  int on = 0, n = 0;
  for (int64_t t = 0; t < 10 * period_ns; t += kMs, ++n) on += led_level(mode, t) ? 1 : 0;
  return static_cast<double>(on) / n;
}

int rising_edges_per_second(LedMode mode) {
  int edges = 0;
  bool last = false;  // the LED was off before t = 0
  for (int64_t t = 0; t < 10'000 * kMs; t += kMs) {
    const bool now = led_level(mode, t);
    edges += (now && !last) ? 1 : 0;
    last = now;
  }
  return edges / 10;
}

TEST(FirmwareControls, LedPatternsAreDistinct) {
  EXPECT_EQ(rising_edges_per_second(LedMode::zeroing), 1);
  EXPECT_NEAR(duty(LedMode::zeroing, 1000 * kMs), 0.5, 0.01);
  EXPECT_EQ(rising_edges_per_second(LedMode::calibrating), 4);
  EXPECT_NEAR(duty(LedMode::calibrating, 250 * kMs), 0.5, 0.01);
  EXPECT_EQ(rising_edges_per_second(LedMode::fault), 2);
  EXPECT_NEAR(duty(LedMode::fault, 1000 * kMs), 0.2, 0.01);
  EXPECT_DOUBLE_EQ(duty(LedMode::tracking, 1000 * kMs), 1.0);
  EXPECT_DOUBLE_EQ(duty(LedMode::off, 1000 * kMs), 0.0);
}

TEST(FirmwareControls, LedModeFollowsTrackerStateAndFaultWins) {
  EXPECT_EQ(led_mode(TrackerState::zeroing, false), LedMode::zeroing);
  EXPECT_EQ(led_mode(TrackerState::calibrating, false), LedMode::calibrating);
  EXPECT_EQ(led_mode(TrackerState::tracking, false), LedMode::tracking);
  EXPECT_EQ(led_mode(TrackerState::tracking, true), LedMode::fault);
  EXPECT_EQ(led_mode(TrackerState::zeroing, true), LedMode::fault);
}

}  // namespace
