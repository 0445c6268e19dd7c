// A fixed-size latency histogram (no allocation): 10 us bins up to 100 ms, plus the exact maximum.
// Used by the output writer for "data-ready edge to output line".
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>

namespace elbowcal::firmware {

class LatencyHistogram {
 public:
  static constexpr int64_t kBinNs = 10'000;      ///< bin width [ns]: 10 us
  static constexpr std::size_t kBins = 10'000;   ///< 10 us * 10000 = 100 ms; later values go in the last bin

  void add(int64_t latency_ns) {
    const int64_t v = latency_ns < 0 ? 0 : latency_ns;
    std::size_t bin = static_cast<std::size_t>(v / kBinNs);
    if (bin >= kBins) bin = kBins - 1;
    ++bins_[bin];
    ++count_;
    if (v > max_ns_) max_ns_ = v;
  }
  uint64_t count() const { return count_; }
  int64_t max_ns() const { return max_ns_; }
  /// Upper edge of the bin holding the q-quantile (0 < q <= 1) [ns]; 0 when empty.
  int64_t quantile_ns(double q) const {
    if (count_ == 0) return 0;
    const auto rank = static_cast<uint64_t>(q * static_cast<double>(count_) + 0.5);
    const uint64_t target = rank < 1 ? 1 : (rank > count_ ? count_ : rank);
    uint64_t seen = 0;
    for (std::size_t i = 0; i < kBins; ++i) {
      seen += bins_[i];
      if (seen >= target) {
        const int64_t edge = static_cast<int64_t>(i + 1) * kBinNs;
        return edge < max_ns_ ? edge : max_ns_;
      }
    }
    return max_ns_;
  }

 private:
  std::array<uint32_t, kBins> bins_{};
  uint64_t count_ = 0;
  int64_t max_ns_ = 0;
};

}  // namespace elbowcal::firmware
