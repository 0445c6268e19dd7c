// The portable math of core/ and sim/ (portable_math.hpp): only + - * / and exact operations.
#include "elbowcal/portable_math.hpp"

#include <array>
#include <cmath>
#include <cstdint>
#include <limits>

#include "elbowcal/types.hpp"  // kPi

namespace elbowcal {

namespace {

// atan(t) for t in [0, 1]. Above tan(pi/8) it uses atan(t) = pi/4 + atan((t - 1) / (t + 1)), which maps
// t onto |z| <= tan(pi/8) ~ 0.414; there the odd Taylor series to z^45 (u = z^2 <= 0.172) is below
// 2^-56 relative. One division and one addition of rounding error, no iterated reduction.
// (-1)^n / (2n + 3), n = 0..21, rounded once at compile time (IEEE division, as at run time).
constexpr std::array<double, 22> kAtanCoefficients = [] {
  std::array<double, 22> c{};
  for (int n = 0; n < 22; ++n) c[n] = ((n % 2 == 0) ? 1.0 : -1.0) / static_cast<double>(2 * n + 3);
  return c;
}();

double atan_series(double z) {
  const double u = z * z;
  // atan z = z - z u P(u), P(u) = sum_n kAtanCoefficients[n] u^n (Horner from the top).
  double p = 0.0;
  for (int n = 21; n >= 0; --n) p = kAtanCoefficients[n] + u * p;
  return z - z * u * p;
}

double atan_unit(double t) {
  constexpr double kTanPi8 = 0.41421356237309503;  // tan(pi/8) = sqrt(2) - 1
  if (t <= kTanPi8) return atan_series(t);
  return 0.25 * kPi + atan_series((t - 1.0) / (t + 1.0));
}

// --- The simulator's sin/cos/log (portable_sincos_sim, portable_log).

// pi/2 = kPio2Hi + kPio2Mid + kPio2Lo, the first two with 30 significant bits so k * part is exact for
// |k| < 2^23 (Cody-Waite reduction).
constexpr double kPio2Hi = 0x1.921fb54800000p+0;
constexpr double kPio2Mid = -0x1.de973dc800000p-31;
constexpr double kPio2Lo = -0x1.9d9cceba3f91fp-62;
constexpr double kTwoOverPi = 0x1.45f306dc9c883p-1;
// ln 2 = kLn2Hi + kLn2Lo, kLn2Hi with 32 bits so e * kLn2Hi is exact for every double exponent.
constexpr double kLn2Hi = 0x1.62e42ff000000p-1;
constexpr double kLn2Lo = -0x1.718432a1b0e26p-35;
constexpr double kSqrtHalf = 0x1.6a09e667f3bcdp-1;

constexpr double inv_factorial(int n) {
  double f = 1.0;
  for (int i = 2; i <= n; ++i) f *= i;
  return 1.0 / f;
}

// Taylor series on |r| <= pi/4 (+ rounding slop): the first omitted terms are below 1e-19.
double sin_kernel(double r) {
  // sin r = r + r z (-1/3! + z/5! - z^2/7! + ... + z^7/17!), z = r^2
  const double z = r * r;
  double p = inv_factorial(17);
  p = p * z - inv_factorial(15);
  p = p * z + inv_factorial(13);
  p = p * z - inv_factorial(11);
  p = p * z + inv_factorial(9);
  p = p * z - inv_factorial(7);
  p = p * z + inv_factorial(5);
  p = p * z - inv_factorial(3);
  return r + r * z * p;
}

double cos_kernel(double r) {
  // cos r = 1 - z/2 + z^2 (1/4! - z/6! + ... - z^7/18!)
  const double z = r * r;
  double p = -inv_factorial(18);
  p = p * z + inv_factorial(16);
  p = p * z - inv_factorial(14);
  p = p * z + inv_factorial(12);
  p = p * z - inv_factorial(10);
  p = p * z + inv_factorial(8);
  p = p * z - inv_factorial(6);
  p = p * z + inv_factorial(4);
  return (1.0 - 0.5 * z) + z * z * p;
}

}  // namespace

// --- Tick path.

double portable_atan2(double y, double x) {
  if (std::isnan(x) || std::isnan(y)) return x + y;
  const double pi_2 = 0.5 * kPi;
  const bool x_negative = std::signbit(x);
  const double ax = std::fabs(x);
  const double ay = std::fabs(y);
  double r;
  if (std::isinf(ax) || std::isinf(ay)) {
    if (std::isinf(ax) && std::isinf(ay)) {
      r = x_negative ? 0.75 * kPi : 0.25 * kPi;
    } else if (std::isinf(ay)) {
      r = pi_2;
    } else {
      r = x_negative ? kPi : 0.0;
    }
  } else if (ay == 0.0) {
    r = x_negative ? kPi : 0.0;  // atan2(+-0, -0 or negative) = +-pi
  } else if (ax == 0.0) {
    r = pi_2;
  } else if (ay <= ax) {
    const double a = atan_unit(ay / ax);
    r = x_negative ? kPi - a : a;
  } else {
    const double a = pi_2 - atan_unit(ax / ay);
    r = x_negative ? kPi - a : a;
  }
  return std::signbit(y) ? -r : r;
}

void portable_sincos(double x, double& sin_x, double& cos_x) {
  if (!std::isfinite(x)) {
    sin_x = cos_x = std::numeric_limits<double>::quiet_NaN();
    return;
  }
  // x = k pi/2 + r, |r| <= pi/4, with pi/2 split Cody-Waite style: kPi2Hi has 33 significant bits,
  // so k * kPi2Hi is exact for |k| < 2^20.
  constexpr double kPi2Hi = 1.5707963267341256141662597656250;     // pi/2 rounded to 33 bits
  constexpr double kPi2Lo = 6.077100506506192203e-11;             // pi/2 - kPi2Hi
  const double k = std::nearbyint(x * (2.0 / kPi));
  const double r = (x - k * kPi2Hi) - k * kPi2Lo;
  const double u = r * r;
  // Taylor to r^19 (sin) and r^20 (cos): below 1e-19 for |r| <= pi/4.
  double ps = -1.0 / 121645100408832000.0;            // -1/19!
  ps = 1.0 / 355687428096000.0 + u * ps;             // 1/17!
  ps = -1.0 / 1307674368000.0 + u * ps;              // -1/15!
  ps = 1.0 / 6227020800.0 + u * ps;                  // 1/13!
  ps = -1.0 / 39916800.0 + u * ps;                   // -1/11!
  ps = 1.0 / 362880.0 + u * ps;                      // 1/9!
  ps = -1.0 / 5040.0 + u * ps;                       // -1/7!
  ps = 1.0 / 120.0 + u * ps;                         // 1/5!
  ps = -1.0 / 6.0 + u * ps;                          // -1/3!
  const double s = r + r * u * ps;
  double pc = 1.0 / 2432902008176640000.0;           // 1/20!
  pc = -1.0 / 6402373705728000.0 + u * pc;           // -1/18!
  pc = 1.0 / 20922789888000.0 + u * pc;              // 1/16!
  pc = -1.0 / 87178291200.0 + u * pc;                // -1/14!
  pc = 1.0 / 479001600.0 + u * pc;                   // 1/12!
  pc = -1.0 / 3628800.0 + u * pc;                    // -1/10!
  pc = 1.0 / 40320.0 + u * pc;                       // 1/8!
  pc = -1.0 / 720.0 + u * pc;                        // -1/6!
  pc = 1.0 / 24.0 + u * pc;                          // 1/4!
  pc = -0.5 + u * pc;                                // -1/2!
  const double c = 1.0 + u * pc;
  const long quadrant = static_cast<long>(std::fmod(k, 4.0) + 4.0) % 4;
  switch (quadrant) {
    case 0: sin_x = s; cos_x = c; break;
    case 1: sin_x = c; cos_x = -s; break;
    case 2: sin_x = -s; cos_x = -c; break;
    default: sin_x = -c; cos_x = s; break;
  }
}

// --- Simulator and synthetic test inputs.

void portable_sincos_sim(double x, double& sin_x, double& cos_x) {
  if (!std::isfinite(x)) {
    sin_x = cos_x = std::numeric_limits<double>::quiet_NaN();
    return;
  }
  if (std::abs(x) <= 0.78539816339744828) {  // |x| <= pi/4: no reduction (keeps -0 and tiny x exact)
    sin_x = x == 0.0 ? x : sin_kernel(x);  // sin(-0) = -0
    cos_x = cos_kernel(x);
    return;
  }
  const double k = std::nearbyint(x * kTwoOverPi);  // round half to even: exact and deterministic
  const double r = ((x - k * kPio2Hi) - k * kPio2Mid) - k * kPio2Lo;
  const double s = sin_kernel(r);
  const double c = cos_kernel(r);
  const double k_mod = std::fmod(k, 4.0);  // exact
  const int quadrant = static_cast<int>(k_mod < 0.0 ? k_mod + 4.0 : k_mod);
  switch (quadrant) {
    case 0: sin_x = s; cos_x = c; break;
    case 1: sin_x = c; cos_x = -s; break;
    case 2: sin_x = -s; cos_x = -c; break;
    default: sin_x = -c; cos_x = s; break;
  }
}

double portable_sin_sim(double x) {
  double s = 0.0;
  double c = 0.0;
  portable_sincos_sim(x, s, c);
  return s;
}

double portable_cos_sim(double x) {
  double s = 0.0;
  double c = 0.0;
  portable_sincos_sim(x, s, c);
  return c;
}

double portable_log(double x) {
  if (std::isnan(x) || x < 0.0) return std::numeric_limits<double>::quiet_NaN();
  if (x == 0.0) return -std::numeric_limits<double>::infinity();
  if (std::isinf(x)) return x;
  int e = 0;
  double m = std::frexp(x, &e);  // x = m 2^e, m in [0.5, 1), exact (also for denormals)
  if (m < kSqrtHalf) {
    m *= 2.0;
    --e;
  }
  // log m = 2 atanh(z), z = (m - 1)/(m + 1), |z| <= 0.172: series in w = z^2 to w^10 (next term < 1e-18).
  const double f = m - 1.0;
  const double z = f / (m + 1.0);
  const double w = z * z;
  double p = 1.0 / 21.0;
  p = p * w + 1.0 / 19.0;
  p = p * w + 1.0 / 17.0;
  p = p * w + 1.0 / 15.0;
  p = p * w + 1.0 / 13.0;
  p = p * w + 1.0 / 11.0;
  p = p * w + 1.0 / 9.0;
  p = p * w + 1.0 / 7.0;
  p = p * w + 1.0 / 5.0;
  p = p * w + 1.0 / 3.0;
  // 2 atanh(z) = 2z (1 + w p) with 2z = f - z f: the large part f stays exact.
  const double log_m = f - (z * f - 2.0 * z * w * p);
  const double ed = static_cast<double>(e);
  return ed * kLn2Hi + (log_m + ed * kLn2Lo);
}

}  // namespace elbowcal
