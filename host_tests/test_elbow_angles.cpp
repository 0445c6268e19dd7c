// Tests of the generalised Euler decomposition (elbowcal/elbow_angles.hpp).
#include "elbowcal/elbow_angles.hpp"

#include "elbowcal/portable_math.hpp"
#include "elbowcal/zero_pose.hpp"
#include "test_portable_inputs.hpp"
#include "counting_operator_new.hpp"

#include <gtest/gtest.h>

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <new>
#include <random>

namespace elbowcal {
namespace {

constexpr double kTol = 1e-9;

struct Rng {
  explicit Rng(uint64_t seed) : gen(seed) {}
  double uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(gen); }
  Vec3 unit_vector() {
    test::Normal n(0.0, 1.0);
    Vec3 v = elbowcal::test::draw3(n, gen);
    return v.normalized();
  }
  Mat3 rotation() {
    test::Normal n(0.0, 1.0);
    Quat q = elbowcal::test::draw_quat(n, gen);
    q.normalize();
    return q.toRotationMatrix();
  }
  std::mt19937_64 gen;
};

// Wrapped difference, so pi and -pi+eps compare as close.
double angle_diff(double x, double y) { return std::fabs(std::remainder(x - y, 2.0 * kPi)); }

struct AxisSetup {
  Vec3 flexion_axis_upper;    // a
  Vec3 pronation_axis_fore;   // b
  Vec3 pronation_zero_upper;  // b' = R0 b
  Vec3 carrying_axis_upper;   // c = a x b' / |.|
  Mat3 r_zero;                // R0
  double axis_angle_rad;      // angle(a, b')
};

// Random a, R0 and b such that angle(a, R0 b) = axis_angle_rad.
AxisSetup make_axes(Rng& rng, double axis_angle_rad) {
  AxisSetup s;
  s.flexion_axis_upper = rng.unit_vector();
  Vec3 perp = rng.unit_vector().cross(s.flexion_axis_upper).normalized();
  s.pronation_zero_upper =
      s.flexion_axis_upper * test::portable_cos(axis_angle_rad) + perp * test::portable_sin(axis_angle_rad);
  s.r_zero = rng.rotation();
  s.pronation_axis_fore = s.r_zero.transpose() * s.pronation_zero_upper;
  s.carrying_axis_upper = s.flexion_axis_upper.cross(s.pronation_zero_upper).normalized();
  s.axis_angle_rad = axis_angle_rad;
  return s;
}

// The model, built independently of the code under test (axis-angle rotations from the simulator's
// portable sin/cos, test_portable_inputs.hpp, not the core's).
Mat3 model_rotation(const AxisSetup& s, double flex, double carry, double pro) {
  return test::angle_axis(flex, s.flexion_axis_upper).toRotationMatrix() *
         test::angle_axis(carry, s.carrying_axis_upper).toRotationMatrix() * s.r_zero *
         test::angle_axis(pro, s.pronation_axis_fore).toRotationMatrix();
}

void expect_in_range(const ElbowAngles& e) {
  for (double v : {e.flexion_rad, e.pronation_rad, e.carrying_rad}) {
    EXPECT_TRUE(std::isfinite(v));
    EXPECT_GT(v, -kPi);
    EXPECT_LE(v, kPi);
  }
}

TEST(ElbowAngles, RecoversKnownAnglesOnRandomNonOrthogonalAxes) {
  for (uint64_t seed = 1; seed <= 8; ++seed) {
    Rng rng(seed);
    double worst = 0.0;
    for (int i = 0; i < 2000; ++i) {
      const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
      const double flex = rng.uniform(-kPi, kPi);
      const double pro = rng.uniform(-kPi, kPi);
      // Carrying within +-40 deg is always on the small-|carrying| branch for axis angles 45..135.
      const double carry = rng.uniform(-40.0, 40.0) * kRadPerDeg;
      const Mat3 r = model_rotation(s, flex, carry, pro);
      ElbowAngles e;
      ASSERT_TRUE(decompose_elbow(r, s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e));
      expect_in_range(e);
      worst = std::max({worst, angle_diff(e.flexion_rad, flex), angle_diff(e.pronation_rad, pro),
                        angle_diff(e.carrying_rad, carry)});
    }
    EXPECT_LT(worst, kTol) << "seed " << seed;
  }
}

TEST(ElbowAngles, IdentityRelativeToZeroGivesZero) {
  for (uint64_t seed = 11; seed <= 15; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 200; ++i) {
      const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
      ElbowAngles e{1.0, 1.0, 1.0};
      ASSERT_TRUE(decompose_elbow(s.r_zero, s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e));
      EXPECT_LT(std::fabs(e.flexion_rad), 1e-12);
      EXPECT_LT(std::fabs(e.pronation_rad), 1e-12);
      EXPECT_LT(std::fabs(e.carrying_rad), 1e-12);
    }
  }
}

TEST(ElbowAngles, PureTwoDofMotionHasZeroCarrying) {
  for (uint64_t seed = 21; seed <= 25; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 500; ++i) {
      const AxisSetup s = make_axes(rng, rng.uniform(60.0, 120.0) * kRadPerDeg);
      const double flex = rng.uniform(-0.3, 2.6);
      const double pro = rng.uniform(-1.5, 1.5);
      ElbowAngles e;
      ASSERT_TRUE(decompose_elbow(model_rotation(s, flex, 0.0, pro), s.r_zero, s.flexion_axis_upper,
                                  s.pronation_axis_fore, e));
      EXPECT_LT(std::fabs(e.carrying_rad), kTol);
      EXPECT_LT(angle_diff(e.flexion_rad, flex), kTol);
      EXPECT_LT(angle_diff(e.pronation_rad, pro), kTol);
    }
  }
}

TEST(ElbowAngles, AnglesNearPlusMinusPi) {
  const double eps = 1e-7;
  const double cases[] = {kPi, -kPi, kPi - eps, -kPi + eps, kPi - 1e-12, -kPi + 1e-12};
  for (uint64_t seed = 31; seed <= 34; ++seed) {
    Rng rng(seed);
    for (double big : cases) {
      for (int which = 0; which < 2; ++which) {
        const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
        const double other = rng.uniform(-kPi, kPi);
        const double flex = which == 0 ? big : other;
        const double pro = which == 0 ? other : big;
        const double carry = rng.uniform(-0.5, 0.5);
        ElbowAngles e;
        ASSERT_TRUE(decompose_elbow(model_rotation(s, flex, carry, pro), s.r_zero,
                                    s.flexion_axis_upper, s.pronation_axis_fore, e));
        expect_in_range(e);
        EXPECT_LT(angle_diff(e.flexion_rad, flex), kTol) << big;
        EXPECT_LT(angle_diff(e.pronation_rad, pro), kTol) << big;
        EXPECT_LT(angle_diff(e.carrying_rad, carry), kTol) << big;
      }
    }
  }
  // wrap_pi (types.hpp) wraps into the closed [-pi, pi]: both ends keep their bits.
  EXPECT_EQ(wrap_pi(-kPi), -kPi);
  EXPECT_EQ(wrap_pi(kPi), kPi);
  EXPECT_NEAR(wrap_pi(3.0 * kPi + 0.25), -kPi + 0.25, 1e-12);
}

// Any rotation decomposes (c is orthogonal to a and b'), and the returned branch has |carrying|
// no larger than the one it was built with.
TEST(ElbowAngles, AnyRotationRoundTripsAndSmallCarryingBranchIsChosen) {
  for (uint64_t seed = 41; seed <= 46; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 1000; ++i) {
      const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
      ElbowAngleDecomposer dec;
      ASSERT_TRUE(dec.set_axes(s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore));
      const double carry = rng.uniform(-kPi, kPi);
      const Mat3 r = (i % 2 == 0) ? model_rotation(s, rng.uniform(-kPi, kPi), carry,
                                                   rng.uniform(-kPi, kPi))
                                  : rng.rotation();
      ElbowAngles e;
      ASSERT_TRUE(dec.decompose(r, e));
      expect_in_range(e);
      Mat3 back;
      ASSERT_TRUE(dec.compose(e, back));
      EXPECT_LT((back - r).cwiseAbs().maxCoeff(), kTol);
      if (i % 2 == 0) {
        EXPECT_LE(std::fabs(e.carrying_rad), std::fabs(carry) + 1e-12);
      }
    }
  }
}

// carrying = -axis_angle or pi - axis_angle puts Q b' on +-a: flexion and pronation are coupled.
TEST(ElbowAngles, GimbalLockStaysFiniteAndExact) {
  for (uint64_t seed = 51; seed <= 55; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 100; ++i) {
      const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
      const double carry = (i % 2 == 0) ? -s.axis_angle_rad : kPi - s.axis_angle_rad;
      const double pro = rng.uniform(-kPi, kPi);  // sequenced, the last argument first (x86-64's order)
      const double flex = rng.uniform(-kPi, kPi);
      const Mat3 r = model_rotation(s, flex, carry, pro);
      ElbowAngleDecomposer dec;
      ASSERT_TRUE(dec.set_axes(s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore));
      ElbowAngles e;
      ASSERT_TRUE(dec.decompose(r, e));
      expect_in_range(e);
      Mat3 back;
      ASSERT_TRUE(dec.compose(e, back));
      EXPECT_LT((back - r).cwiseAbs().maxCoeff(), kTol);
    }
  }
}

TEST(ElbowAngles, NearParallelAxesAreRefusedWithoutNaN) {
  const double refused_deg[] = {0.0, 1e-9, 1e-3, 1.0, 4.9, 175.1, 179.999, 180.0};
  const double accepted_deg[] = {5.1, 30.0, 174.9};
  for (uint64_t seed = 61; seed <= 65; ++seed) {
    Rng rng(seed);
    for (double deg : refused_deg) {
      const AxisSetup s = make_axes(rng, deg * kRadPerDeg);
      const Mat3 r = rng.rotation();
      ElbowAngles e{0.125, -0.25, 0.5};
      EXPECT_FALSE(decompose_elbow(r, s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e))
          << deg;
      EXPECT_EQ(e.flexion_rad, 0.125);
      EXPECT_EQ(e.pronation_rad, -0.25);
      EXPECT_EQ(e.carrying_rad, 0.5);
      Mat3 out = Mat3::Constant(7.0);
      EXPECT_FALSE(compose_elbow(e, s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, out));
      EXPECT_EQ(out, Mat3::Constant(7.0));
    }
    for (double deg : accepted_deg) {
      const AxisSetup s = make_axes(rng, deg * kRadPerDeg);
      ElbowAngles e;
      EXPECT_TRUE(decompose_elbow(rng.rotation(), s.r_zero, s.flexion_axis_upper,
                                  s.pronation_axis_fore, e))
          << deg;
      expect_in_range(e);
    }
  }
}

TEST(ElbowAngles, NonFiniteAndInvalidInputsAreRefused) {
  Rng rng(71);
  const AxisSetup s = make_axes(rng, 80.0 * kRadPerDeg);
  const Mat3 r = model_rotation(s, 0.5, 0.05, -0.4);
  const double bad_values[] = {std::numeric_limits<double>::quiet_NaN(),
                               std::numeric_limits<double>::infinity(),
                               -std::numeric_limits<double>::infinity()};
  for (double bad : bad_values) {
    for (int idx = 0; idx < 9; ++idx) {
      ElbowAngles e{0.125, -0.25, 0.5};
      Mat3 r_bad = r;
      r_bad(idx / 3, idx % 3) = bad;
      EXPECT_FALSE(decompose_elbow(r_bad, s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e));
      Mat3 r0_bad = s.r_zero;
      r0_bad(idx / 3, idx % 3) = bad;
      EXPECT_FALSE(decompose_elbow(r, r0_bad, s.flexion_axis_upper, s.pronation_axis_fore, e));
      if (idx < 3) {
        Vec3 a_bad = s.flexion_axis_upper;
        a_bad(idx) = bad;
        EXPECT_FALSE(decompose_elbow(r, s.r_zero, a_bad, s.pronation_axis_fore, e));
        Vec3 b_bad = s.pronation_axis_fore;
        b_bad(idx) = bad;
        EXPECT_FALSE(decompose_elbow(r, s.r_zero, s.flexion_axis_upper, b_bad, e));
      }
      EXPECT_EQ(e.flexion_rad, 0.125);
      EXPECT_EQ(e.pronation_rad, -0.25);
      EXPECT_EQ(e.carrying_rad, 0.5);
    }
    ElbowAngleDecomposer dec;
    ASSERT_TRUE(dec.set_axes(s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore));
    Mat3 out = Mat3::Constant(3.0);
    EXPECT_FALSE(dec.compose(ElbowAngles{bad, 0.0, 0.0}, out));
    EXPECT_FALSE(dec.compose(ElbowAngles{0.0, bad, 0.0}, out));
    EXPECT_FALSE(dec.compose(ElbowAngles{0.0, 0.0, bad}, out));
    EXPECT_EQ(out, Mat3::Constant(3.0));
  }
  ElbowAngles e{0.125, -0.25, 0.5};
  EXPECT_FALSE(decompose_elbow(r, s.r_zero, Vec3::Zero(), s.pronation_axis_fore, e));
  EXPECT_FALSE(decompose_elbow(r, s.r_zero, s.flexion_axis_upper, Vec3::Zero(), e));
  EXPECT_FALSE(decompose_elbow(r, 2.0 * s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e));
  EXPECT_FALSE(decompose_elbow(r, -s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e));
  EXPECT_FALSE(decompose_elbow(r, Mat3::Zero(), s.flexion_axis_upper, s.pronation_axis_fore, e));
  EXPECT_FALSE(decompose_elbow(Mat3::Zero(), s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, e));
  EXPECT_EQ(e.flexion_rad, 0.125);
  EXPECT_EQ(e.pronation_rad, -0.25);
  EXPECT_EQ(e.carrying_rad, 0.5);
  // Not ready: nothing written.
  ElbowAngleDecomposer fresh;
  EXPECT_FALSE(fresh.ready());
  EXPECT_FALSE(fresh.decompose(r, e));
  EXPECT_EQ(e.flexion_rad, 0.125);
}

TEST(ElbowAngles, AxisSignFlipsNegateTheirAngles) {
  for (uint64_t seed = 81; seed <= 86; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 300; ++i) {
      const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
      const double pro = rng.uniform(-kPi, kPi);  // sequenced, the last argument first (x86-64's order)
      const double carry = rng.uniform(-0.6, 0.6);
      const double flex = rng.uniform(-kPi, kPi);
      const Mat3 r = model_rotation(s, flex, carry, pro);
      ElbowAngles base, flip_a, flip_b;
      ASSERT_TRUE(decompose_elbow(r, s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore, base));
      ASSERT_TRUE(decompose_elbow(r, s.r_zero, -s.flexion_axis_upper, s.pronation_axis_fore, flip_a));
      ASSERT_TRUE(decompose_elbow(r, s.r_zero, s.flexion_axis_upper, -s.pronation_axis_fore, flip_b));
      // a -> -a: flexion negates; c = a x b' flips too, so carrying negates; pronation unchanged.
      EXPECT_LT(angle_diff(flip_a.flexion_rad, -base.flexion_rad), kTol);
      EXPECT_LT(angle_diff(flip_a.carrying_rad, -base.carrying_rad), kTol);
      EXPECT_LT(angle_diff(flip_a.pronation_rad, base.pronation_rad), kTol);
      // b -> -b: pronation negates, carrying negates, flexion unchanged.
      EXPECT_LT(angle_diff(flip_b.pronation_rad, -base.pronation_rad), kTol);
      EXPECT_LT(angle_diff(flip_b.carrying_rad, -base.carrying_rad), kTol);
      EXPECT_LT(angle_diff(flip_b.flexion_rad, base.flexion_rad), kTol);
    }
  }
}

TEST(ElbowAngles, NonUnitAxesAreNormalisedAndFailedSetKeepsCoefficients) {
  Rng rng(91);
  const AxisSetup s = make_axes(rng, 100.0 * kRadPerDeg);
  const Mat3 r = model_rotation(s, 1.2, -0.1, 0.7);
  ElbowAngleDecomposer dec;
  ASSERT_TRUE(dec.set_axes(s.r_zero, 3.5 * s.flexion_axis_upper, 0.02 * s.pronation_axis_fore));
  EXPECT_NEAR(dec.coefficients().axis_angle_rad, 100.0 * kRadPerDeg, 1e-12);
  ElbowAngles e;
  ASSERT_TRUE(dec.decompose(r, e));
  EXPECT_NEAR(e.flexion_rad, 1.2, kTol);
  EXPECT_NEAR(e.carrying_rad, -0.1, kTol);
  EXPECT_NEAR(e.pronation_rad, 0.7, kTol);
  // A refused update keeps the previous axes.
  EXPECT_FALSE(dec.set_axes(s.r_zero, s.flexion_axis_upper, s.r_zero.transpose() * s.flexion_axis_upper));
  ElbowAngles e2;
  ASSERT_TRUE(dec.decompose(r, e2));
  EXPECT_EQ(e2.flexion_rad, e.flexion_rad);
  EXPECT_EQ(e2.pronation_rad, e.pronation_rad);
  EXPECT_EQ(e2.carrying_rad, e.carrying_rad);
}

TEST(ElbowAngles, QuaternionInputMatchesMatrixInput) {
  for (uint64_t seed = 111; seed <= 114; ++seed) {
    Rng rng(seed);
    const AxisSetup s = make_axes(rng, rng.uniform(45.0, 135.0) * kRadPerDeg);
    ElbowAngleDecomposer dec;
    ASSERT_TRUE(dec.set_axes(s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore));
    for (int i = 0; i < 200; ++i) {
      const double pro = rng.uniform(-kPi, kPi);  // sequenced, the last argument first (x86-64's order)
      const double carry = rng.uniform(-0.5, 0.5);
      const double flex = rng.uniform(-kPi, kPi);
      const Mat3 r = model_rotation(s, flex, carry, pro);
      Quat q(r);
      if (i % 2 == 1) q.coeffs() *= -2.5;  // scale and sign do not matter
      ElbowAngles from_m, from_q;
      ASSERT_TRUE(dec.decompose(r, from_m));
      ASSERT_TRUE(dec.decompose(q, from_q));
      EXPECT_LT(angle_diff(from_q.flexion_rad, from_m.flexion_rad), 1e-12);
      EXPECT_LT(angle_diff(from_q.pronation_rad, from_m.pronation_rad), 1e-12);
      EXPECT_LT(angle_diff(from_q.carrying_rad, from_m.carrying_rad), 1e-12);
    }
    ElbowAngles e{0.125, 0.0, 0.0};
    EXPECT_FALSE(dec.decompose(Quat(0.0, 0.0, 0.0, 0.0), e));
    EXPECT_FALSE(dec.decompose(Quat(std::numeric_limits<double>::quiet_NaN(), 0.0, 0.0, 0.0), e));
    EXPECT_EQ(e.flexion_rad, 0.125);
  }
}

TEST(ElbowAngles, PronationAxisIsSignedProximal) {
  for (uint64_t seed = 121; seed <= 126; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 200; ++i) {
      const Vec3 b = rng.unit_vector();
      // The forearm's "up" at the zero pose: its elevation angle relative to b decides the sign.
      const double elevation = rng.uniform(-kPi / 2, kPi / 2);  // of the proximal end above horizontal
      const Vec3 perp = rng.unit_vector().cross(b).normalized();
      const Vec3 up = b * test::portable_sin(elevation) + perp * test::portable_cos(elevation);
      Vec3 out = Vec3::Constant(9.0);
      const bool ok = sign_pronation_axis_proximal(b, 9.81 * up, out);
      if (std::fabs(test::portable_sin(elevation)) < 0.17) {
        EXPECT_FALSE(ok);
        EXPECT_EQ(out, Vec3::Constant(9.0));
      } else {
        ASSERT_TRUE(ok);
        EXPECT_GT(out.dot(up), 0.0);
        EXPECT_EQ(out, test::portable_sin(elevation) > 0.0 ? b : Vec3(-b));
      }
    }
  }
  Vec3 out = Vec3::Constant(9.0);
  EXPECT_FALSE(sign_pronation_axis_proximal(Vec3::Zero(), Vec3::UnitZ(), out));
  EXPECT_FALSE(sign_pronation_axis_proximal(Vec3::UnitZ(), Vec3::Zero(), out));
  EXPECT_FALSE(sign_pronation_axis_proximal(Vec3(std::nan(""), 0, 1), Vec3::UnitZ(), out));
  EXPECT_EQ(out, Vec3::Constant(9.0));
}

// The documented conventions end to end, on an anatomical arm with random sensor mountings.
// Earth/body frame: x anterior, y to the subject's left, z up. Zero pose: arm hanging, elbow
// extended, palm forward (thumb lateral). Forearm segment = upper-arm segment * Rot(-y, flexion) *
// carrying offset * Rot(z, twist), z being the forearm's proximal axis. Anatomical pronation
// (thumb lateral -> anterior) is twist = +p on a right arm (thumb at -y) and twist = -p on a left
// arm (thumb at +y). The zero comes from ZeroPoseDetector, b's sign from its forearm accel.
TEST(ElbowAngles, AnatomicalSignConventionsEndToEnd) {
  for (uint64_t seed = 131; seed <= 138; ++seed) {
    for (bool right_arm : {true, false}) {
      Rng rng(seed);
      const Mat3 mount_upper = rng.rotation();  // sensor -> segment
      const Mat3 mount_fore = rng.rotation();
      const double heading = rng.uniform(-kPi, kPi);
      const Vec3 tilt_axis = rng.unit_vector();
      const Mat3 upper_seg = (test::angle_axis(heading, Vec3::UnitZ()) *
                              test::angle_axis(rng.uniform(0.0, 10.0) * kRadPerDeg, tilt_axis))
                                 .toRotationMatrix();
      const Mat3 carrying_offset =
          test::angle_axis((right_arm ? 12.0 : -12.0) * kRadPerDeg, Vec3::UnitX()).toRotationMatrix();
      auto r_upper_from_fore = [&](double flexion, double pronation) {
        const double twist = right_arm ? pronation : -pronation;
        const Mat3 fore_seg = upper_seg * test::angle_axis(flexion, -Vec3::UnitY()).toRotationMatrix() *
                              carrying_offset * test::angle_axis(twist, Vec3::UnitZ()).toRotationMatrix();
        const Mat3 r1 = upper_seg * mount_upper;
        const Mat3 r2 = fore_seg * mount_fore;
        return std::pair<Mat3, Mat3>(r1, r2);
      };

      // Sanity of the setup: positive pronation moves the thumb anteriorly.
      {
        const Vec3 thumb_seg = right_arm ? Vec3(-Vec3::UnitY()) : Vec3(Vec3::UnitY());
        const auto [r1, r2] = r_upper_from_fore(0.0, 0.3);
        const Mat3 fore_seg = r2 * mount_fore.transpose();
        const Vec3 thumb_earth = fore_seg * thumb_seg;
        const Vec3 anterior = upper_seg * Vec3::UnitX();
        ASSERT_GT(thumb_earth.dot(anterior), 0.25);
      }

      // Zero pose from the detector (arm hanging, MTw-class noise).
      ZeroPoseDetector det;
      test::Normal n(0.0, 1.0);
      auto noise = [&](double sd) { return Vec3(n(rng.gen) * sd, n(rng.gen) * sd, n(rng.gen) * sd); };
      const auto [r1_zero, r2_zero] = r_upper_from_fore(0.0, 0.0);
      for (int i = 0; i < 150; ++i) {
        const Quat jitter(test::angle_axis(0.05 * kRadPerDeg, rng.unit_vector()));
        det.update(noise(0.0017), r1_zero.transpose() * Vec3::UnitZ() * kGravity_m_s2 + noise(0.03),
                   noise(0.0017), r2_zero.transpose() * Vec3::UnitZ() * kGravity_m_s2 + noise(0.03),
                   Quat(r1_zero.transpose() * r2_zero) * jitter);
      }
      ASSERT_TRUE(det.has_zero());

      // Axes as an estimator would give them: right up to sign.
      const Vec3 flexion_axis = mount_upper.transpose() * -Vec3::UnitY();  // flexion > 0 = hand forward
      const Vec3 pronation_unsigned = (rng.uniform(0.0, 1.0) < 0.5 ? -1.0 : 1.0) *
                                      (mount_fore.transpose() * Vec3::UnitZ());
      Vec3 pronation_axis;
      ASSERT_TRUE(sign_pronation_axis_proximal(pronation_unsigned, det.zero_pose().acc_dir_fore,
                                               pronation_axis));
      EXPECT_LT((pronation_axis - mount_fore.transpose() * Vec3::UnitZ()).norm(), 1e-12);

      ElbowAngleDecomposer dec;
      ASSERT_TRUE(dec.set_axes(det.zero_pose().r_upper_from_fore, flexion_axis, pronation_axis));
      for (int i = 0; i < 200; ++i) {
        const double flexion = rng.uniform(-10.0, 145.0) * kRadPerDeg;
        const double pronation = rng.uniform(-85.0, 85.0) * kRadPerDeg;
        const auto [r1, r2] = r_upper_from_fore(flexion, pronation);
        ElbowAngles e;
        ASSERT_TRUE(dec.decompose(Mat3(r1.transpose() * r2), e));
        // The tracker's side rule: report +pronation_rad on a right arm, -pronation_rad on a left.
        const double reported_pronation = right_arm ? e.pronation_rad : -e.pronation_rad;
        EXPECT_NEAR(e.flexion_rad, flexion, 0.05 * kRadPerDeg);
        EXPECT_NEAR(reported_pronation, pronation, 0.05 * kRadPerDeg);
        EXPECT_NEAR(e.carrying_rad, 0.0, 0.05 * kRadPerDeg);
      }
    }
  }
}

// portable_atan2 / portable_sincos against long double references (80-bit on x86, 128-bit on
// aarch64), in ulps of the double result.
TEST(ElbowAngles, PortableTrigMatchesLongDouble) {
  auto ulps = [](double got, long double ref) {
    const double r = static_cast<double>(ref);
    const double ulp = std::max(std::nextafter(std::fabs(r), INFINITY) - std::fabs(r),
                                std::numeric_limits<double>::denorm_min());
    return static_cast<double>(std::fabs(static_cast<long double>(got) - ref) / ulp);
  };
  double worst_atan2 = 0.0;
  double worst_sin = 0.0;
  double worst_cos = 0.0;
  for (uint64_t seed = 141; seed <= 145; ++seed) {
    Rng rng(seed);
    for (int i = 0; i < 20000; ++i) {
      // Magnitudes over many decades, all sign combinations.
      // Sequenced: the exponent first, as GCC evaluates the arguments on x86-64.
      const int ey = static_cast<int>(rng.uniform(-30, 30));
      const double y = std::ldexp(rng.uniform(-1.0, 1.0), ey);
      const int ex = static_cast<int>(rng.uniform(-30, 30));
      const double x = std::ldexp(rng.uniform(-1.0, 1.0), ex);
      const double got = portable_atan2(y, x);
      worst_atan2 = std::max(worst_atan2, ulps(got, std::atan2(static_cast<long double>(y),
                                                               static_cast<long double>(x))));
      const double a = rng.uniform(-20.0, 20.0);
      double s = 0.0, c = 0.0;
      portable_sincos(a, s, c);
      // Absolute error near the zeros of sin/cos: measure in ulps of 1.
      const long double sa = std::sin(static_cast<long double>(a));
      const long double ca = std::cos(static_cast<long double>(a));
      worst_sin = std::max(worst_sin, static_cast<double>(std::fabs(s - sa)) / 1.1102230246251565e-16);
      worst_cos = std::max(worst_cos, static_cast<double>(std::fabs(c - ca)) / 1.1102230246251565e-16);
    }
  }
  std::printf("worst: atan2 %.2f ulp, sin %.2f ulp(1), cos %.2f ulp(1)\n", worst_atan2, worst_sin,
              worst_cos);
  EXPECT_LT(worst_atan2, 4.0);
  EXPECT_LT(worst_sin, 4.0);
  EXPECT_LT(worst_cos, 4.0);

  // IEEE special cases, as std::atan2.
  const double inf = std::numeric_limits<double>::infinity();
  const double cases[][2] = {{0.0, 0.0},   {-0.0, 0.0},  {0.0, -0.0}, {-0.0, -0.0}, {1.0, 0.0},
                             {-1.0, 0.0},  {0.0, 1.0},   {0.0, -1.0}, {-0.0, -1.0}, {inf, 1.0},
                             {-inf, 1.0},  {1.0, inf},   {1.0, -inf}, {-1.0, -inf}, {inf, inf},
                             {inf, -inf},  {-inf, -inf}, {1.0, 1.0},  {-1.0, -1.0}, {1e-310, 1.0},
                             {1.0, 1e-310}, {1e300, 1e-300}};
  for (const auto& yx : cases) {
    const double got = portable_atan2(yx[0], yx[1]);
    const double want = std::atan2(yx[0], yx[1]);
    EXPECT_NEAR(got, want, 4e-16) << yx[0] << "," << yx[1];
    EXPECT_EQ(std::signbit(got), std::signbit(want)) << yx[0] << "," << yx[1];
  }
  EXPECT_TRUE(std::isnan(portable_atan2(std::nan(""), 1.0)));
  EXPECT_TRUE(std::isnan(portable_atan2(1.0, std::nan(""))));
  double s = 0.0, c = 0.0;
  portable_sincos(inf, s, c);
  EXPECT_TRUE(std::isnan(s) && std::isnan(c));
  portable_sincos(0.0, s, c);
  EXPECT_EQ(s, 0.0);
  EXPECT_EQ(c, 1.0);
}

// Bit-identical results on every platform (x86-64, aarch64, armhf; the cross builds run this test
// under qemu): inputs from an integer-only generator (splitmix64; std::normal_distribution would call
// libm's log), outputs hashed bit by bit. The golden digest changes only when the arithmetic of
// set_axes()/decompose()/compose() changes on purpose; it was produced on x86-64 and checked with
// the aarch64 and armhf cross builds under qemu (docs/angles.md, "Bit-identical results").
uint64_t splitmix64(uint64_t& state) {
  uint64_t z = (state += 0x9E3779B97F4A7C15ULL);
  z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
  z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
  return z ^ (z >> 31);
}
double unit_interval(uint64_t& state) {  // exact: 53 random bits times 2^-53
  return static_cast<double>(splitmix64(state) >> 11) * (1.0 / 9007199254740992.0);
}
void hash_double(uint64_t& h, double v) {
  uint64_t bits = 0;
  std::memcpy(&bits, &v, sizeof bits);
  for (int i = 0; i < 8; ++i) {
    h ^= (bits >> (8 * i)) & 0xFFU;
    h *= 0x100000001B3ULL;  // FNV-1a
  }
}

uint64_t decomposition_digest() {
  uint64_t state = 20261212;
  uint64_t h = 0xCBF29CE484222325ULL;
  // One draw per statement: the evaluation order of function arguments differs between compilers
  // and targets. Scalar normalisation: Eigen's vectorised norm() sums in another order on armhf.
  auto sym = [&] { return 2.0 * unit_interval(state) - 1.0; };
  auto vec = [&] {
    Vec3 v;
    for (int k = 0; k < 3; ++k) v(k) = sym();
    return v;
  };
  auto rot = [&] {
    double c[4];
    for (double& x : c) x = sym();
    const double n = std::sqrt(c[0] * c[0] + c[1] * c[1] + c[2] * c[2] + c[3] * c[3]);
    return Mat3(Quat(c[0] / n, c[1] / n, c[2] / n, c[3] / n).toRotationMatrix());
  };
  for (int i = 0; i < 2000; ++i) {
    ElbowAngleDecomposer dec;
    const Mat3 r_zero = rot();
    const Vec3 a = vec();
    const Vec3 b = vec();
    if (!dec.set_axes(r_zero, a, b)) {
      hash_double(h, -1.0);
      continue;
    }
    const Mat3 r = rot();
    ElbowAngles e;
    if (dec.decompose(r, e)) {
      hash_double(h, e.flexion_rad);
      hash_double(h, e.pronation_rad);
      hash_double(h, e.carrying_rad);
      Mat3 back;
      if (dec.compose(e, back)) {
        for (int k = 0; k < 9; ++k) hash_double(h, back(k / 3, k % 3));
      }
    }
    hash_double(h, dec.coefficients().axis_angle_rad);
    double s = 0.0, c = 0.0;
    portable_sincos(10.0 * sym(), s, c);
    hash_double(h, s);
    hash_double(h, c);
    const double y = sym();
    const double x = sym();
    hash_double(h, portable_atan2(y, x));
  }
  return h;
}

TEST(ElbowAngles, DecompositionIsBitIdenticalAcrossPlatforms) {
  const uint64_t digest = decomposition_digest();
  EXPECT_EQ(digest, decomposition_digest());  // deterministic within a run
  std::printf("decomposition digest 0x%016llx\n", static_cast<unsigned long long>(digest));
  EXPECT_EQ(digest, 0xf4ba5694c520fb71ULL) << "the arithmetic differs from the reference platform's";
}

TEST(ElbowAngles, DecomposeDoesNotAllocate) {
  Rng rng(101);
  const AxisSetup s = make_axes(rng, 85.0 * kRadPerDeg);
  ElbowAngleDecomposer dec;
  ASSERT_TRUE(dec.set_axes(s.r_zero, s.flexion_axis_upper, s.pronation_axis_fore));
  Mat3 rs[64];
  for (Mat3& m : rs) m = rng.rotation();
  ElbowAngles e;
  double sum = 0.0;
  const test::AllocationCounter allocations;  // decompose() must not allocate
  for (int i = 0; i < 10000; ++i) {
    if (dec.decompose(rs[i % 64], e)) sum += e.flexion_rad;
  }
  EXPECT_EQ(allocations.count(), 0u);
  EXPECT_TRUE(std::isfinite(sum));
}

}  // namespace
}  // namespace elbowcal
