// Platform-independent transcendental functions: the one home of the portable math of core/ and sim/.
//
// libm's atan2, sin, cos, exp and log are not correctly rounded, and glibc picks FMA variants of them
// at run time on x86-64 while ARM builds run other code, so the same input can give results that
// differ in the last bit between the laptop and the device. The functions here use only + - * / and
// exact operations (sqrt, nearbyint, fmod, frexp): IEEE 754 rounds each of those correctly, so with
// -ffp-contract=off (top-level CMakeLists.txt) they give the same bits on every IEEE-754 target.
//
// Two sin/cos implementations live here on purpose, each for its own callers, so that neither the
// filter outputs (host_tests/data/golden_cross.txt) nor the simulator's recordings change bits:
// - portable_sincos: the tick path of core/ (angles, zero pose, heading). Two-part pi/2, Taylor to
//   r^19 / r^20 on every argument.
// - portable_sincos_sim (and portable_sin_sim, portable_cos_sim, portable_log): the simulator and the
//   synthetic test inputs. Three-part (113-bit) pi/2, Taylor to r^17 / r^18, |x| <= pi/4 unreduced.
// The two agree to a few ulp, not bit for bit.
//
// libm calls that remain in core/, and why the targets still agree:
// - std::sqrt everywhere (norms, the filters' normalisation, Cholesky, formal std): correctly rounded
//   by IEEE 754, so bit-identical on every target.
// - std::atan2 only in axis_angle_rad (joint_axis_estimator.cpp, reports). The tracker's circular mean
//   of the heading and AxisEstimator::heading_offset_rad / heading_window_rad use portable_atan2:
//   std::atan2 gave other last bits on armhf (glibc's non-FMA build) than on x86-64 and aarch64, and
//   the armhf golden differed from second 15 of seed 1 on.
// - std::cos / std::sin of the start heading in AxisStepPolicy::start_from (axis_step_policy.hpp;
//   the tracker passes 0, whose cos 1 and sin 0 every libm returns exactly) and in
//   AxisEstimator::evaluate (tools and tests, not the tick).
// - std::exp, std::cbrt and std::sin in the OrientationFilter constructor, once, for its gains; the
//   fixed-point filter then rounds them to 2^-24, so only a value at a rounding boundary could differ.
// None of these is guaranteed to round the same on x86-64 and ARM. The cross-target golden
// (test_cross_golden under qemu-aarch64 and qemu-arm, docs/cross.md) shows that they give the same
// bits for the inputs it covers. Portable versions in their place would change the x86-64 bits too
// (and the golden), so they stay libm.
#pragma once

namespace elbowcal {

/// atan2 with IEEE special cases (signed zeros, infinities, NaN propagation); result in [-pi, pi].
/// Accuracy (test PortableTrigMatchesLongDouble): a few ulp.
double portable_atan2(double y, double x);
/// sin and cos of x [rad] for the tick path; accurate for |x| up to ~1e5 rad, deterministic beyond.
/// NaN/Inf give NaN. Accuracy (test PortableTrigMatchesLongDouble): a few ulp.
void portable_sincos(double x, double& sin_x, double& cos_x);

/// sin and cos of x [rad] for the simulator and synthetic test inputs; NaN for non-finite x.
/// Within about 1 ulp of the true value (test SimPortableMath.SinCosMatchLibm); correct range
/// reduction for |x| < 1e7 rad.
void portable_sincos_sim(double x, double& sin_x, double& cos_x);
double portable_sin_sim(double x);
double portable_cos_sim(double x);
/// Natural logarithm; NaN for x < 0 or NaN, -inf for 0, +inf for +inf (test SimPortableMath.LogMatchesLibm).
double portable_log(double x);

}  // namespace elbowcal
