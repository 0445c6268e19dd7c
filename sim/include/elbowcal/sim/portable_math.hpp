// Deterministic sin, cos and log for the simulator. libm's results may differ in the last bit between
// x86-64 (where glibc picks FMA variants at run time) and ARM, which would make the same seed give
// different recordings on the laptop and on the device. These use only + - * / and exact operations
// (nearbyint, frexp, ldexp), so with -ffp-contract=off they give the same bits on every IEEE-754 host.
// Accuracy: within about 1 ulp of the true value (test Sim.PortableMathMatchesLibm); correct range
// reduction for |x| < 1e7 rad (the simulator reduces its phases to [0, 2 pi) first anyway).
#pragma once

namespace elbowcal::sim {

/// sin and cos of x [rad]; NaN for non-finite x.
void portable_sincos(double x, double& sin_x, double& cos_x);
double portable_sin(double x);
double portable_cos(double x);
/// Natural logarithm; NaN for x < 0 or NaN, -inf for 0, +inf for +inf.
double portable_log(double x);

}  // namespace elbowcal::sim
