// The passes over the window: cost J, half gradient J^T e and Gauss-Newton matrix J^T J at one
// evaluation point, hand-vectorised (4 float lanes). pass_fixed: 4 parameters (a1, a2, b1, b2) from
// the stored M and R(1<-2); pass_heading: 5 (with delta) from the stored earth-frame data.
//
// Per-sample arithmetic in float (GCC/Clang vector extensions: plain IEEE +, -, *, / lane by lane,
// so the bits are the same on SSE2, NEON and scalar VFP); sums in float over blocks of samples, then
// in double in a fixed order. Empty slots are zero and contribute nothing. Each block runs two loops
// per chunk of vectors: the first computes each vector's residual, weight and gradient factors into
// scratch, the second accumulates them. Same arithmetic and order as one fused loop (same bits), but
// each loop body is short enough for the out-of-order window to overlap iterations of the division's
// dependency chain. Derivation: docs/axis-estimator.md.
#pragma once

#include <Eigen/Core>
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>

#include "elbowcal/axis_math.hpp"

namespace elbowcal {
namespace axis_detail {

/// Sums of one pass over the window.
struct PassSums {
  double cost = 0.0;                  ///< sum e^2 at the evaluation point [rad^2/s^2]
  Vec5 half_gradient = Vec5::Zero();  ///< sum J_k^T e_k [rad^2/s^2 / rad]; delta entry 0 in fixed mode
  Mat5 gauss_newton = Mat5::Zero();   ///< sum J_k^T J_k [rad^2/s^2 / rad^2]; delta row 0 in fixed mode
  int degenerate = 0;                 ///< samples clamped at the evaluation point
};

/// Four float lanes (GCC/Clang vector extension); comparisons give I4 lane masks (-1 / 0).
typedef float F4 __attribute__((vector_size(16)));
typedef int32_t I4 __attribute__((vector_size(16)));
constexpr int kLanes = 4;
inline F4 splat(float x) { return F4{x, x, x, x}; }
inline F4 load4(const float* p) {
  F4 v;
  __builtin_memcpy(&v, p, sizeof v);
  return v;
}
/// load4 from a 16-byte aligned address (lets SSE fold the load into an arithmetic operand).
inline F4 load4_aligned(const float* p) { return load4(static_cast<const float*>(__builtin_assume_aligned(p, 16))); }

/// Float entries stored per sample. Fixed heading: M (9, row-major), R(1<-2) (9). Estimated
/// heading: R1 (9), R2 (9), R1 w1 (3), R2 w2 (3).
constexpr int kSampleColumns = 24;
/// The window's samples, one float array per entry; kPadded is the capacity rounded up to the lanes.
/// The storage must be 64-byte aligned (the passes load 16-byte aligned vectors).
template <std::size_t kPadded>
using SampleColumns = std::array<std::array<float, kPadded>, kSampleColumns>;

/// Float sums of one block of samples over kParams parameters: 0 cost (N^2 w), 1..kParams half
/// gradient (N w g_i), then J^T J's upper triangle (w g_i g_j, i <= j) row by row; and the
/// degenerate lanes counted (the masks are -1, so they are subtracted).
template <int kParams>
struct BlockSums {
  static constexpr int kSums = 1 + kParams + kParams * (kParams + 1) / 2;
  std::array<F4, kSums> sum;
  I4 degenerate;

  void clear() {
    for (auto& x : sum) x = splat(0.0f);
    degenerate = I4{0, 0, 0, 0};
  }
  /// One vector of samples: g the gradient factors dN + c ds, nw = N w, wgt = w, e2 = N^2 w.
  void add(const F4 (&g)[kParams], F4 nw, F4 wgt, F4 e2) {
    sum[0] += e2;
    int idx = 1 + kParams;
    for (int i = 0; i < kParams; ++i) {
      sum[1 + i] += nw * g[i];
      const F4 wg = wgt * g[i];
      for (int j = i; j < kParams; ++j) sum[idx++] += wg * g[j];
    }
  }
};

/// The skeleton both passes share: blocks of kBlockVectors vectors summed in float, each in chunks
/// of kChunkVectors vectors run through map (vector k -> scratch, degenerate count) and then
/// accumulate (scratch -> block sums); the block sums are added to double lane by lane in a fixed
/// order and unpacked into PassSums.
template <int kParams, int kBlockVectors, int kChunkVectors, int kScratch, class Map, class Accumulate>
PassSums block_pass(int padded, const Map& map, const Accumulate& accumulate) {
  using Block = BlockSums<kParams>;
  std::array<double, Block::kSums> acc{};
  int64_t degenerate_total = 0;
  F4 scratch[kChunkVectors][kScratch];
  for (int k0 = 0; k0 < padded; k0 += kBlockVectors * kLanes) {
    Block blk;
    blk.clear();
    const int k_end = std::min(k0 + kBlockVectors * kLanes, padded);
    for (int c0 = k0; c0 < k_end; c0 += kChunkVectors * kLanes) {
      const int c_end = std::min(c0 + kChunkVectors * kLanes, k_end);
      for (int k = c0; k < c_end; k += kLanes) map(k, scratch[(k - c0) / kLanes], blk.degenerate);
      for (int k = c0; k < c_end; k += kLanes) accumulate(k, scratch[(k - c0) / kLanes], blk);
    }
    for (int i = 0; i < Block::kSums; ++i) {
      for (int l = 0; l < kLanes; ++l) acc[i] += static_cast<double>(blk.sum[i][l]);
    }
    for (int l = 0; l < kLanes; ++l) degenerate_total += blk.degenerate[l];
  }
  PassSums out;
  out.cost = acc[0];
  out.degenerate = static_cast<int>(degenerate_total);
  for (int i = 0; i < kParams; ++i) out.half_gradient[i] = acc[1 + i];
  int idx = 1 + kParams;
  for (int i = 0; i < kParams; ++i) {
    for (int j = i; j < kParams; ++j) {
      out.gauss_newton(i, j) = acc[idx];
      out.gauss_newton(j, i) = acc[idx];
      ++idx;
    }
  }
  return out;
}

/// y = A x for the 3x3 matrix A whose entry (i, j) is the column first + row_stride i + col_stride j
/// (strides 3, 1: the stored matrix; 1, 3: its transpose), each row summed left to right.
template <class Load, class X>
inline void mat3_vec(const Load& load, int first, int row_stride, int col_stride, X x0, X x1, X x2, F4 (&y)[3]) {
  for (int i = 0; i < 3; ++i) {
    const int c = first + row_stride * i;
    y[i] = load(c) * x0 + load(c + col_stride) * x1 + load(c + 2 * col_stride) * x2;
  }
}

/// Fixed heading: the pass at (a, b) in the tangent bases ta, tb, from M and R(1<-2) per sample;
/// float block sums over 32 samples. degenerate_sin2 = degenerate_sin_min^2 [1].
template <std::size_t kPadded>
PassSums pass_fixed(const SampleColumns<kPadded>& columns, const Vec3& a, const Tangent& ta, const Vec3& b,
                    const Tangent& tb, float degenerate_sin2) {
  const auto f = [](double x) { return static_cast<float>(x); };
  const float av[3] = {f(a[0]), f(a[1]), f(a[2])};
  const float b0 = f(b[0]), b1 = f(b[1]), b2 = f(b[2]);
  const float pv[3] = {f(ta(0, 0)), f(ta(1, 0)), f(ta(2, 0))};  // flexion tangent 1
  const float qv[3] = {f(ta(0, 1)), f(ta(1, 1)), f(ta(2, 1))};  // flexion tangent 2
  const float c0 = f(tb(0, 0)), c1 = f(tb(1, 0)), c2 = f(tb(2, 0));  // pronation tangent 1
  const float e0 = f(tb(0, 1)), e1 = f(tb(1, 1)), e2 = f(tb(2, 1));  // pronation tangent 2
  const F4 eps = splat(degenerate_sin2);
  const F4 one = splat(1.0f);
  const F4 zero = splat(0.0f);
  // Per vector into scratch: g0..g3, N w, w, N^2 w.
  const auto map = [&](int k, F4* st, I4& degenerate_count) {
    // Aligned: the columns are 64-byte aligned and kPadded a multiple of 4, so k is a 16-byte step.
    const auto load = [&](int c) { return load4_aligned(&columns[c][k]); };
    // Row by row (few live values): u = M b and v = R b one component at a time, dotted at once
    // with a and the flexion tangents; w = M^T a and z = R^T a accumulated over rows. The first
    // row's products initialise the sums (no addition to zero, so the bits are those of
    // u0 a0 + u1 a1 + u2 a2).
    // t: N, dN/da1, dN/da2, s, ds/da1, ds/da2, w0, w1, w2, z0, z1, z2
    F4 t[12];
#pragma GCC unroll 3
    for (int i = 0; i < 3; ++i) {
      const F4 m0 = load(3 * i), m1 = load(3 * i + 1), m2 = load(3 * i + 2);
      const F4 r0 = load(9 + 3 * i), r1 = load(10 + 3 * i), r2 = load(11 + 3 * i);
      const F4 u = m0 * b0 + m1 * b1 + m2 * b2;
      const F4 v = r0 * b0 + r1 * b1 + r2 * b2;
      const F4 row[12] = {u * av[i], u * pv[i], u * qv[i], v * av[i], v * pv[i], v * qv[i],
                          m0 * av[i], m1 * av[i], m2 * av[i], r0 * av[i], r1 * av[i], r2 * av[i]};
      for (int j = 0; j < 12; ++j) t[j] = i == 0 ? row[j] : t[j] + row[j];
    }
    const F4 num = t[0], dn_a1 = t[1], dn_a2 = t[2], s = t[3], ds_a1 = t[4], ds_a2 = t[5];
    const F4 w0 = t[6], w1 = t[7], w2 = t[8], z0 = t[9], z1 = t[10], z2 = t[11];
    const F4 dn_b1 = w0 * c0 + w1 * c1 + w2 * c2;
    const F4 dn_b2 = w0 * e0 + w1 * e1 + w2 * e2;
    const F4 ds_b1 = z0 * c0 + z1 * c1 + z2 * c2;
    const F4 ds_b2 = z0 * e0 + z1 * e1 + z2 * e2;
    const F4 d2 = one - s * s;  // |a x R b|^2
    const I4 degenerate = d2 < eps;  // lanes: -1 where clamped
    const F4 wgt = one / (degenerate ? eps : d2);
    const F4 nw = num * wgt;
    const F4 coupling = degenerate ? zero : nw * s;  // d/ds of 1/D; 0 where D is clamped
    degenerate_count -= degenerate;
    st[0] = dn_a1 + coupling * ds_a1;
    st[1] = dn_a2 + coupling * ds_a2;
    st[2] = dn_b1 + coupling * ds_b1;
    st[3] = dn_b2 + coupling * ds_b2;
    st[4] = nw;
    st[5] = wgt;
    st[6] = nw * num;
  };
  const auto accumulate = [](int, const F4* st, BlockSums<4>& blk) {
    const F4 g[4] = {st[0], st[1], st[2], st[3]};
    blk.add(g, st[4], st[5], st[6]);
  };
  return block_pass<4, 8, 8, 7>(static_cast<int>(kPadded), map, accumulate);
}

/// Estimated heading: the pass with 5 parameters (a1, a2, b1, b2, delta) in earth coordinates.
/// A0 = R1 a, B0 = Rz(delta) R2 b, W = -R1 w1 + Rz R2 w2 (IMU1's earth frame); N = W . (A0 x B0),
/// s = A0 . B0, and d/d delta of Rz X is z x Rz X. The tangent derivatives are not formed one by
/// one: dN + c ds along R1 t is t . R1^T (B0 x W + c B0), along Rz R2 t it is
/// t . R2^T Rz^T (W x A0 + c A0) (c = N s w, the coupling), so only A0 and B0 are mapped per sample.
/// Float block sums over 128 samples in chunks of 32.
template <std::size_t kPadded>
PassSums pass_heading(const SampleColumns<kPadded>& columns, const Vec3& a, const Tangent& ta, const Vec3& b,
                      const Tangent& tb, const Eigen::Vector2d& heading, float degenerate_sin2) {
  const auto f = [](double x) { return static_cast<float>(x); };
  const float a0 = f(a[0]), a1 = f(a[1]), a2 = f(a[2]);
  const float p0 = f(ta(0, 0)), p1 = f(ta(1, 0)), p2 = f(ta(2, 0));
  const float q0 = f(ta(0, 1)), q1 = f(ta(1, 1)), q2 = f(ta(2, 1));
  const float b0 = f(b[0]), b1 = f(b[1]), b2 = f(b[2]);
  const float c0 = f(tb(0, 0)), c1 = f(tb(1, 0)), c2 = f(tb(2, 0));
  const float e0 = f(tb(0, 1)), e1 = f(tb(1, 1)), e2 = f(tb(2, 1));
  const float cd = f(heading[0]), sd = f(heading[1]);
  const F4 eps = splat(degenerate_sin2);
  const F4 one = splat(1.0f);
  const F4 zero = splat(0.0f);
  // Per vector into scratch: ua (3), Rz^T ub (3), g4, N w, w, N^2 w.
  const auto map = [&](int k, F4* st, I4& degenerate_count) {
    // Aligned: the columns are 64-byte aligned and kPadded a multiple of 4, so k is a 16-byte step.
    const auto load = [&](int c) { return load4_aligned(&columns[c][k]); };
    // A0 = R1 a; B0 = Rz R2 b; W = Rz W2 - W1.
    F4 a_e[3], b_2[3];
    mat3_vec(load, 0, 3, 1, a0, a1, a2, a_e);
    mat3_vec(load, 9, 3, 1, b0, b1, b2, b_2);
    const F4 ax = a_e[0], ay = a_e[1], az = a_e[2];
    const F4 bx2 = b_2[0], by2 = b_2[1], bz = b_2[2];
    const F4 bx = bx2 * cd - by2 * sd;
    const F4 by = bx2 * sd + by2 * cd;
    const F4 w2x = load(21), w2y = load(22);
    const F4 vx = w2x * cd - w2y * sd;  // Rz W2
    const F4 vy = w2x * sd + w2y * cd;
    const F4 wx = vx - load(18), wy = vy - load(19), wz = load(23) - load(20);
    // cr = A0 x B0, N = W . cr, s = A0 . B0
    const F4 cr0 = ay * bz - az * by;
    const F4 cr1 = az * bx - ax * bz;
    const F4 cr2 = ax * by - ay * bx;
    const F4 num = wx * cr0 + wy * cr1 + wz * cr2;
    const F4 s = ax * bx + ay * by + az * bz;
    const F4 d2 = one - s * s;
    const I4 degenerate = d2 < eps;
    const F4 wgt = one / (degenerate ? eps : d2);
    const F4 nw = num * wgt;
    const F4 coupling = degenerate ? zero : nw * s;
    // ua = B0 x W + c B0 (flexion side), ub = W x A0 + c A0 (pronation side)
    const F4 uax = by * wz - bz * wy + coupling * bx;
    const F4 uay = bz * wx - bx * wz + coupling * by;
    const F4 uaz = bx * wy - by * wx + coupling * bz;
    const F4 ubx = wy * az - wz * ay + coupling * ax;
    const F4 uby = wz * ax - wx * az + coupling * ay;
    const F4 ubz = wx * ay - wy * ax + coupling * az;
    degenerate_count -= degenerate;
    st[0] = uax;
    st[1] = uay;
    st[2] = uaz;
    st[3] = ubx * cd + uby * sd;  // Rz^T ub
    st[4] = uby * cd - ubx * sd;
    st[5] = ubz;
    st[6] = vx * cr1 - vy * cr0 + bx * uby - by * ubx;  // delta: z . (Rz W2 x cr) + z . (B0 x ub)
    st[7] = nw;
    st[8] = wgt;
    st[9] = nw * num;
  };
  const auto accumulate = [&](int k, const F4* st, BlockSums<5>& blk) {
    const auto load = [&](int c) { return load4_aligned(&columns[c][k]); };
    const F4 uax = st[0], uay = st[1], uaz = st[2], rbx = st[3], rby = st[4], ubz = st[5];
    // R1^T ua and R2^T Rz^T ub, then the flexion and the pronation tangents
    F4 va[3], vb[3];
    mat3_vec(load, 0, 1, 3, uax, uay, uaz, va);
    mat3_vec(load, 9, 1, 3, rbx, rby, ubz, vb);
    const F4 g[5] = {va[0] * p0 + va[1] * p1 + va[2] * p2, va[0] * q0 + va[1] * q1 + va[2] * q2,
                     vb[0] * c0 + vb[1] * c1 + vb[2] * c2, vb[0] * e0 + vb[1] * e1 + vb[2] * e2, st[6]};
    blk.add(g, st[7], st[8], st[9]);
  };
  return block_pass<5, 32, 8, 10>(static_cast<int>(kPadded), map, accumulate);
}

}  // namespace axis_detail
}  // namespace elbowcal
