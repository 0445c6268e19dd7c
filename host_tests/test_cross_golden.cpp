// Cross-architecture golden test: the same inputs give the same bits on x86-64, aarch64 and armhf.
//
// Streams, each hashed (FNV-1a over the IEEE bit patterns) in blocks of one second so that a mismatch
// names the first second that differs:
//   input     the simulator's noisy samples (elbowcal::sim::ArmSimulator, portable sin/cos/log);
//   counts    the same quantised to the chips' integer counts: the input of every stream below, so
//             that they test the core alone;
//   fixed6d   OrientationFilter<Q7_24>, 6D, both IMUs: orientation, bias, rest flag;
//   fixed9d   OrientationFilter<Q7_24>, 9D: as above plus the magnetic-disturbance flag;
//   double9d  OrientationFilter<double>, 9D (the tracker's filters);
//   tracker   ElbowTracker, every field of every TrackerOutput.
// The golden file host_tests/data/golden_cross.txt is generated on x86-64 (see docs/cross.md):
//   ELBOWCAL_UPDATE_GOLDEN=1 build/<dir>/host_tests/test_cross_golden
// and the test compares against it on every architecture (under qemu-aarch64 / qemu-arm in CI).
// A mismatch on x86-64 after a deliberate change to core/ or sim/ means: regenerate. A mismatch on ARM
// only is a portability bug (FMA contraction, libm, evaluation order): do not regenerate, fix it.
#include <gtest/gtest.h>

#include <bit>
#include <cinttypes>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include "elbowcal/fixed_point.hpp"
#include "elbowcal/orientation_filter.hpp"
#include "elbowcal/sim/arm_simulator.hpp"
#include "elbowcal/tracker.hpp"

namespace elbowcal {
namespace {

const std::string kGoldenPath = std::string(ELBOWCAL_SOURCE_DIR) + "/host_tests/data/golden_cross.txt";

constexpr uint64_t kSeeds[] = {1, 7, 20261212};
constexpr double kDurationS = 30.0;
constexpr std::size_t kBlockSamples = 100;  // one second at 100 Hz

/// FNV-1a, 64 bit, over the exact bits of what is fed to it.
class Fnv {
 public:
  void add_u64(uint64_t v) {
    for (int i = 0; i < 8; ++i) {
      hash_ ^= (v >> (8 * i)) & 0xffu;
      hash_ *= 0x100000001b3ull;
    }
  }
  void add(double v) { add_u64(std::bit_cast<uint64_t>(v)); }
  void add(bool v) { add_u64(v ? 1u : 0u); }
  void add(const Vec3& v) {
    add(v.x());
    add(v.y());
    add(v.z());
  }
  void add(const Quat& q) {
    add(q.w());
    add(q.x());
    add(q.y());
    add(q.z());
  }
  uint64_t value() const { return hash_; }

 private:
  uint64_t hash_ = 0xcbf29ce484222325ull;
};

/// One stream's block hashes plus a readable last value (for the failure message).
struct Stream {
  std::vector<uint64_t> blocks;
  Fnv current;
  std::size_t in_block = 0;
  std::string last;

  void end_sample() {
    if (++in_block == kBlockSamples) flush();
  }
  void flush() {
    if (in_block == 0) return;
    blocks.push_back(current.value());
    current = Fnv{};
    in_block = 0;
  }
};

std::string hexfloat(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%a", v);
  return buf;
}

using Results = std::map<std::string, Stream>;  // key: "<stream> seed=<seed>"

template <class T>
void add_filter(Fnv& h, const OrientationFilter<T>& f, bool with_mag) {
  h.add(f.orientation());
  h.add(f.gyro_bias_rad_s());
  h.add(f.is_resting());
  if (with_mag) h.add(f.mag_disturbed());
}

/// Sensor resolution of the board's chips at the firmware's full scales: LSM6DSO gyro 2000 dps
/// (70 mdps/LSB), accelerometer 16 g (0.488 mg/LSB); LIS3MDL 4 gauss (6842 LSB/gauss, 100 uT/gauss).
constexpr double kGyroLsb_rad_s = 70e-3 * kRadPerDeg;
constexpr double kAccLsb_m_s2 = 0.488e-3 * 9.80665;
constexpr double kMagLsb_uT = 100.0 / 6842.0;

double quantize(double v, double lsb) {
  const long long c = std::llround(v / lsb);
  const long long clamped = c > 32767 ? 32767 : (c < -32768 ? -32768 : c);
  return static_cast<double>(clamped) * lsb;
}
Vec3 quantize(const Vec3& v, double lsb) { return Vec3(quantize(v.x(), lsb), quantize(v.y(), lsb), quantize(v.z(), lsb)); }

PairedSample to_counts(const PairedSample& in) {
  PairedSample out = in;
  for (ImuSample* imu : {&out.upper, &out.fore}) {
    imu->gyr_rad_s = quantize(imu->gyr_rad_s, kGyroLsb_rad_s);
    imu->acc_m_s2 = quantize(imu->acc_m_s2, kAccLsb_m_s2);
    imu->mag = quantize(imu->mag, kMagLsb_uT);
  }
  return out;
}

void run_seed(uint64_t seed, Results& results) {
  sim::SimParams params;
  params.seed = seed;
  params.duration_s = kDurationS;
  sim::ArmSimulator simulator(params);
  ASSERT_TRUE(simulator.valid()) << sim::validate(params);
  const double period_s = 1.0 / params.rate_hz;

  const OrientationFilterParams filter_params;
  OrientationFilter<Q7_24> fixed6d_upper(filter_params, period_s), fixed6d_fore(filter_params, period_s);
  OrientationFilter<Q7_24> fixed9d_upper(filter_params, period_s), fixed9d_fore(filter_params, period_s);
  OrientationFilter<double> double9d_upper(filter_params, period_s), double9d_fore(filter_params, period_s);
  ElbowTracker tracker;

  const std::string suffix = " seed=" + std::to_string(seed);
  Stream& input = results["input" + suffix];
  Stream& fixed6d = results["fixed6d" + suffix];
  Stream& fixed9d = results["fixed9d" + suffix];
  Stream& double9d = results["double9d" + suffix];
  Stream& track = results["tracker" + suffix];

  Stream& counts = results["counts" + suffix];

  sim::SimSample s;
  std::size_t n = 0;
  while (simulator.next(s)) {
    input.current.add(s.imu.t_s);
    for (const ImuSample* imu : {&s.imu.upper, &s.imu.fore}) {
      input.current.add(imu->gyr_rad_s);
      input.current.add(imu->acc_m_s2);
      input.current.add(imu->mag);
      input.current.add(imu->has_mag);
    }
    input.end_sample();

    // What the core sees on the device: integer sensor counts times the scale. The simulator's own
    // doubles may differ in the last bit between architectures (stream "input"); their counts
    // differ only if a value lies within an ulp of a rounding boundary.
    const PairedSample p = to_counts(s.imu);
    counts.current.add(p.t_s);
    for (const ImuSample* imu : {&p.upper, &p.fore}) {
      counts.current.add(imu->gyr_rad_s);
      counts.current.add(imu->acc_m_s2);
      counts.current.add(imu->mag);
    }
    counts.end_sample();

    fixed6d_upper.update(p.upper.gyr_rad_s, p.upper.acc_m_s2);
    fixed6d_fore.update(p.fore.gyr_rad_s, p.fore.acc_m_s2);
    add_filter(fixed6d.current, fixed6d_upper, false);
    add_filter(fixed6d.current, fixed6d_fore, false);
    fixed6d.end_sample();

    fixed9d_upper.update(p.upper.gyr_rad_s, p.upper.acc_m_s2, p.upper.mag);
    fixed9d_fore.update(p.fore.gyr_rad_s, p.fore.acc_m_s2, p.fore.mag);
    add_filter(fixed9d.current, fixed9d_upper, true);
    add_filter(fixed9d.current, fixed9d_fore, true);
    fixed9d.end_sample();

    double9d_upper.update(p.upper.gyr_rad_s, p.upper.acc_m_s2, p.upper.mag);
    double9d_fore.update(p.fore.gyr_rad_s, p.fore.acc_m_s2, p.fore.mag);
    add_filter(double9d.current, double9d_upper, true);
    add_filter(double9d.current, double9d_fore, true);
    double9d.end_sample();

    const TrackerOutput o = tracker.tick(p);
    Fnv& h = track.current;
    h.add(o.t_s);
    h.add_u64(static_cast<uint64_t>(o.state));
    h.add(o.angles_valid);
    h.add(o.flexion_deg);
    h.add(o.pronation_deg);
    h.add(o.carrying_deg);
    h.add(o.axes_valid);
    h.add(o.flexion_axis_upper);
    h.add(o.pronation_axis_fore);
    h.add(o.quality);
    h.add_u64(static_cast<uint64_t>(o.hold));
    track.end_sample();
    track.last = "t=" + hexfloat(o.t_s) + " state=" + to_string(o.state) + " flexion_deg=" +
                 hexfloat(o.flexion_deg) + " pronation_deg=" + hexfloat(o.pronation_deg);
    const Quat q = fixed9d_fore.orientation();
    fixed9d.last = "fore q=(" + hexfloat(q.w()) + ", " + hexfloat(q.x()) + ", " + hexfloat(q.y()) + ", " +
                   hexfloat(q.z()) + ")";
    ++n;
  }
  ASSERT_EQ(n, simulator.sample_count());
  for (auto& [key, stream] : results) stream.flush();
  // The fixed-point filter must never have saturated on this realistic input (else it is not a
  // meaningful golden: saturation hides arithmetic differences).
  EXPECT_EQ(Q7_24::saturation_count(), 0u) << "seed " << seed;
}

[[maybe_unused]] std::string format(const Results& results) {
  std::ostringstream out;
  out << "# Golden output of host_tests/test_cross_golden.cpp (FNV-1a per second of samples).\n"
      << "# Generated on x86-64: ELBOWCAL_UPDATE_GOLDEN=1 build/<dir>/host_tests/test_cross_golden\n"
      << "# format: <stream> seed=<seed> block=<second> <hash>\n";
  for (const auto& [key, stream] : results) {
    for (std::size_t b = 0; b < stream.blocks.size(); ++b) {
      char hash[32];
      std::snprintf(hash, sizeof hash, "%016" PRIx64, stream.blocks[b]);
      out << key << " block=" << b << " " << hash << "\n";
    }
  }
  return out.str();
}

/// "<stream> seed=<seed>" -> block hashes, from the golden file.
std::map<std::string, std::vector<uint64_t>> parse(std::istream& in, std::string& error) {
  std::map<std::string, std::vector<uint64_t>> golden;
  std::string line;
  int line_no = 0;
  while (std::getline(in, line)) {
    ++line_no;
    if (line.empty() || line[0] == '#') continue;
    std::istringstream ls(line);
    std::string stream, seed, block, hash;
    if (!(ls >> stream >> seed >> block >> hash) || block.rfind("block=", 0) != 0 || hash.size() != 16) {
      error = kGoldenPath + ":" + std::to_string(line_no) + ": malformed line '" + line + "'";
      return {};
    }
    auto& blocks = golden[stream + " " + seed];
    const std::size_t index = std::stoul(block.substr(6));
    if (index != blocks.size()) {
      error = kGoldenPath + ":" + std::to_string(line_no) + ": block " + std::to_string(index) +
              " out of order (expected " + std::to_string(blocks.size()) + ")";
      return {};
    }
    blocks.push_back(std::stoull(hash, nullptr, 16));
  }
  return golden;
}

const char* architecture() {
#if defined(__x86_64__)
  return "x86-64";
#elif defined(__aarch64__)
  return "aarch64";
#elif defined(__arm__)
  return "arm (32-bit)";
#else
  return "unknown";
#endif
}

class CrossGolden : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    results_ = new Results;
    for (uint64_t seed : kSeeds) run_seed(seed, *results_);
  }
  static void TearDownTestSuite() {
    delete results_;
    results_ = nullptr;
  }
  static Results* results_;
};
Results* CrossGolden::results_ = nullptr;

TEST_F(CrossGolden, MatchesCommittedGolden) {
  const char* update = std::getenv("ELBOWCAL_UPDATE_GOLDEN");
  if (update != nullptr && std::string(update) == "1") {
#if defined(__x86_64__)
    std::ofstream out(kGoldenPath, std::ios::trunc);
    ASSERT_TRUE(out) << "cannot write " << kGoldenPath;
    out << format(*results_);
    ASSERT_TRUE(out.good()) << "write failed: " << kGoldenPath;
    std::printf("wrote %s\n", kGoldenPath.c_str());
    return;
#else
    FAIL() << "the golden file is generated on x86-64 only (this is " << architecture() << ")";
#endif
  }

  std::ifstream in(kGoldenPath);
  ASSERT_TRUE(in) << "missing " << kGoldenPath << " (generate it on x86-64: ELBOWCAL_UPDATE_GOLDEN=1 "
                  << "test_cross_golden)";
  std::string error;
  const auto golden = parse(in, error);
  ASSERT_TRUE(error.empty()) << error;
  ASSERT_EQ(golden.size(), results_->size()) << "the golden file has other streams/seeds than the test";

  for (const auto& [key, stream] : *results_) {
    const auto it = golden.find(key);
    if (it == golden.end()) {
      ADD_FAILURE() << key << ": not in " << kGoldenPath;
      continue;
    }
    const std::vector<uint64_t>& want = it->second;
    EXPECT_EQ(want.size(), stream.blocks.size()) << key << ": number of one-second blocks";
    for (std::size_t b = 0; b < want.size() && b < stream.blocks.size(); ++b) {
      if (want[b] != stream.blocks[b]) {
        ADD_FAILURE() << key << " differs from the x86-64 golden from second " << b << " on (" << architecture()
                      << "); last value here: " << (stream.last.empty() ? "-" : stream.last)
                      << "\n  A deliberate change to core/ or sim/ on x86-64: regenerate (docs/cross.md). "
                      << "On ARM only: a portability bug.";
        break;
      }
    }
  }
}

// The hash is sensitive: flipping the lowest mantissa bit of one input changes it.
TEST(CrossGoldenHash, OneUlpChangesTheHash) {
  Fnv a, b;
  a.add(0.1);
  b.add(std::bit_cast<double>(std::bit_cast<uint64_t>(0.1) + 1));
  EXPECT_NE(a.value(), b.value());
  Fnv c, d;
  c.add(0.0);
  d.add(-0.0);
  EXPECT_NE(c.value(), d.value()) << "signed zeros are different bits";
}

// Independent seeds give independent streams (the golden is not one value repeated).
TEST_F(CrossGolden, SeedsDiffer) {
  for (const char* stream : {"input", "counts", "fixed6d", "fixed9d", "double9d", "tracker"}) {
    const auto& a = results_->at(std::string(stream) + " seed=" + std::to_string(kSeeds[0])).blocks;
    const auto& b = results_->at(std::string(stream) + " seed=" + std::to_string(kSeeds[1])).blocks;
    ASSERT_FALSE(a.empty());
    EXPECT_NE(a.back(), b.back()) << stream;
  }
}

}  // namespace
}  // namespace elbowcal
