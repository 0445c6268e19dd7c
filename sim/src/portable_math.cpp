#include "elbowcal/sim/portable_math.hpp"

#include <cmath>
#include <cstdint>
#include <limits>

namespace elbowcal::sim {

namespace {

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

void portable_sincos(double x, double& sin_x, double& cos_x) {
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

double portable_sin(double x) {
  double s = 0.0;
  double c = 0.0;
  portable_sincos(x, s, c);
  return s;
}

double portable_cos(double x) {
  double s = 0.0;
  double c = 0.0;
  portable_sincos(x, s, c);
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

}  // namespace elbowcal::sim
