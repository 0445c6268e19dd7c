// Fixed-point scalar for the orientation filter: Q-format in an int32 with int64 intermediates.
//
// Fixed<F> holds value = raw / 2^F in a signed 32-bit integer. Fixed<24> is Q7.24: range about
// +-128, resolution 6.0e-8 (as fine as a float's mantissa near 1.0).
//
// Overflow is defined, never undefined behaviour: every operation computes its exact result in int64
// and SATURATES it to [-(2^31-1), 2^31-1] raw (the range is symmetric so that negation never
// overflows). Products and quotients round to nearest (ties away from zero). Division by zero
// saturates to +-max with the sign of the dividend (0/0 = 0). Conversion from double saturates too;
// NaN converts to 0. sqrt of a negative value is 0.
//
// Each Fixed<F> type counts saturation events in a thread-local counter (saturation_count()) so that
// tests and the benchmark can see whether headroom was ever exceeded.
#pragma once

#include <cmath>
#include <cstdint>
#include <limits>
#include <type_traits>

namespace elbowcal {

template <int FracBits>
class Fixed {
  static_assert(FracBits > 0 && FracBits < 31, "Fixed: 1..30 fractional bits");

 public:
  static constexpr int kFracBits = FracBits;
  static constexpr int32_t kRawMax = std::numeric_limits<int32_t>::max();  ///< 2^31-1
  static constexpr int32_t kRawMin = -kRawMax;                             ///< symmetric range
  static constexpr int64_t kOne = int64_t{1} << FracBits;

  constexpr Fixed() = default;
  /// From a double, rounded to nearest and saturated (NaN -> 0). Implicit on purpose: constants.
  constexpr Fixed(double v) : raw_(from_double_raw(v)) {}  // NOLINT(google-explicit-constructor)
  /// Raw constructor.
  static constexpr Fixed from_raw(int32_t raw) {
    Fixed f;
    f.raw_ = raw < kRawMin ? kRawMin : raw;
    return f;
  }
  static constexpr Fixed max() { return from_raw(kRawMax); }
  static constexpr Fixed lowest() { return from_raw(kRawMin); }
  /// Smallest positive value, 2^-F.
  static constexpr Fixed epsilon() { return from_raw(1); }

  constexpr int32_t raw() const { return raw_; }
  constexpr double to_double() const { return static_cast<double>(raw_) / static_cast<double>(kOne); }
  explicit constexpr operator double() const { return to_double(); }

  friend constexpr Fixed operator+(Fixed a, Fixed b) {
    return saturate(int64_t{a.raw_} + int64_t{b.raw_});
  }
  friend constexpr Fixed operator-(Fixed a, Fixed b) {
    return saturate(int64_t{a.raw_} - int64_t{b.raw_});
  }
  friend constexpr Fixed operator-(Fixed a) { return from_raw(-a.raw_); }  // symmetric: no overflow
  friend constexpr Fixed operator*(Fixed a, Fixed b) {
    // |a*b| < 2^62: exact in int64. Round to nearest, ties away from zero.
    const int64_t p = int64_t{a.raw_} * int64_t{b.raw_};
    return saturate(round_shift(p, FracBits));
  }
  friend constexpr Fixed operator/(Fixed a, Fixed b) {
    if (b.raw_ == 0) {
      if (a.raw_ == 0) return Fixed{};
      note_saturation();
      return a.raw_ > 0 ? max() : lowest();
    }
    // (a << F) fits in int64 since |a| < 2^31 and F <= 30. Round to nearest, ties away from zero.
    int64_t num = int64_t{a.raw_} * kOne;
    const int64_t den = int64_t{b.raw_};
    const bool negative = (num < 0) != (den < 0);
    const uint64_t un = static_cast<uint64_t>(num < 0 ? -num : num);
    const uint64_t ud = static_cast<uint64_t>(den < 0 ? -den : den);
    const uint64_t uq = (un + ud / 2) / ud;
    const int64_t q = uq > static_cast<uint64_t>(kRawMax) ? int64_t{kRawMax} + 1 : static_cast<int64_t>(uq);
    return saturate(negative ? -q : q);
  }
  Fixed& operator+=(Fixed b) { return *this = *this + b; }
  Fixed& operator-=(Fixed b) { return *this = *this - b; }
  Fixed& operator*=(Fixed b) { return *this = *this * b; }
  Fixed& operator/=(Fixed b) { return *this = *this / b; }

  friend constexpr bool operator==(Fixed a, Fixed b) { return a.raw_ == b.raw_; }
  friend constexpr auto operator<=>(Fixed a, Fixed b) { return a.raw_ <=> b.raw_; }

  /// Number of saturation events of this type on this thread since the last reset.
  static uint64_t& saturation_count() {
    thread_local uint64_t count = 0;
    return count;
  }

 private:
  static constexpr void note_saturation() {
    if (!std::is_constant_evaluated()) ++saturation_count();
  }
  static constexpr Fixed saturate(int64_t v) {
    Fixed f;
    if (v > kRawMax) {
      note_saturation();
      f.raw_ = kRawMax;
    } else if (v < kRawMin) {
      note_saturation();
      f.raw_ = kRawMin;
    } else {
      f.raw_ = static_cast<int32_t>(v);
    }
    return f;
  }
  static constexpr int64_t round_shift(int64_t v, int shift) {
    const int64_t half = int64_t{1} << (shift - 1);
    // Shift the magnitude so that rounding is symmetric about zero.
    return v >= 0 ? (v + half) >> shift : -((-v + half) >> shift);
  }
  static constexpr int32_t from_double_raw(double v) {
    if (!(v == v)) return 0;  // NaN
    const double scaled = v * static_cast<double>(kOne);
    if (scaled >= static_cast<double>(kRawMax)) {
      note_saturation();
      return kRawMax;
    }
    if (scaled <= static_cast<double>(kRawMin)) {
      note_saturation();
      return kRawMin;
    }
    // Round half away from zero without <cmath> (constexpr).
    const double r = scaled >= 0.0 ? scaled + 0.5 : scaled - 0.5;
    return static_cast<int32_t>(r);
  }

  int32_t raw_ = 0;
};

/// Square root, rounded down to the raw grid; negative -> 0.
template <int F>
constexpr Fixed<F> fixed_sqrt(Fixed<F> a) {
  if (a.raw() <= 0) return Fixed<F>{};
  // sqrt(raw / 2^F) * 2^F = sqrt(raw * 2^F): integer square root of a value < 2^61.
  const uint64_t n = static_cast<uint64_t>(a.raw()) << F;
  uint64_t res = 0;
  uint64_t bit = uint64_t{1} << 62;
  while (bit > n) bit >>= 2;
  uint64_t rem = n;
  while (bit != 0) {
    if (rem >= res + bit) {
      rem -= res + bit;
      res = (res >> 1) + bit;
    } else {
      res >>= 1;
    }
    bit >>= 2;
  }
  return Fixed<F>::from_raw(static_cast<int32_t>(res));  // < 2^31 since n < 2^61
}

template <int F>
constexpr Fixed<F> fixed_abs(Fixed<F> a) {
  return Fixed<F>::from_raw(a.raw() < 0 ? -a.raw() : a.raw());
}

/// Q7.24: the filter's fixed-point scalar (range +-128, resolution 6e-8).
using Q7_24 = Fixed<24>;

/// Scalar operations the filter needs, for float/double (primary) and Fixed<F> (specialisation).
template <class T>
struct ScalarTraits {
  static constexpr T from_double(double v) { return static_cast<T>(v); }
  static constexpr double to_double(T v) { return static_cast<double>(v); }
  static T sqrt(T v) { return std::sqrt(v); }
  static T abs(T v) { return std::fabs(v); }
  /// 1 / n for a positive count (exact rounding in fixed point; no overflow for large n).
  static T reciprocal(uint32_t n) { return T(1) / static_cast<T>(n); }
  static constexpr const char* name() { return sizeof(T) == sizeof(float) ? "float" : "double"; }
};

template <int F>
struct ScalarTraits<Fixed<F>> {
  static constexpr Fixed<F> from_double(double v) { return Fixed<F>(v); }
  static constexpr double to_double(Fixed<F> v) { return v.to_double(); }
  static Fixed<F> sqrt(Fixed<F> v) { return fixed_sqrt(v); }
  static Fixed<F> abs(Fixed<F> v) { return fixed_abs(v); }
  static Fixed<F> reciprocal(uint32_t n) {
    if (n == 0) return Fixed<F>::max();
    const int64_t one = int64_t{1} << F;
    const int64_t r = (one + static_cast<int64_t>(n / 2)) / static_cast<int64_t>(n);
    return Fixed<F>::from_raw(r > Fixed<F>::kRawMax ? Fixed<F>::kRawMax : static_cast<int32_t>(r));
  }
  static constexpr const char* name() { return "fixed"; }
};

}  // namespace elbowcal
