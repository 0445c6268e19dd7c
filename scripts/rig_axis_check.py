#!/usr/bin/env python3
"""What the gyros alone say about a rig's joint axes, window by window (docs/real-rigs.md, "RING rigid
s2s4: what its gyros determine").

For a RING recording (a `.ref.json` with `axis1_optical`, `axis2_optical`, `R0_optical` and the IMU-to-
optical alignments `imu_optical_alignment.imu{1,2}.Q`), the relative orientation R(1<-2) in the IMU frames
is taken from the optical truth, not from any filter:

    R(1<-2)(t) = Q1 Rot(axis1_optical, flexion(t)) R0 Rot(axis2_optical, pronation(t)) Q2^T

with the truth read at t - lag (the recording's `aligned_relative_vs_optical_relative` lag). So the
heading offset and the orientation filters are out of the question: what is left is the joint model
and the gyros. Over each window the method's constraint (omega_r = -omega1 + R omega2 in the plane of
a and R b; e = omega_r . (a x R b) / |a x R b|) is fitted by Gauss-Newton from the reference axes
(`axis1_imu_est`, `axis2_imu_est`: the best start, no search), and printed are the residual (RMS e and
its ratio to RMS |omega_r|), the fitted axes' angles to the reference, and the angle errors one would
get by decomposing the optical R(1<-2) about the fitted axes instead of the reference ones (RMS over the
window's samples, flexion and pronation).

The gyros' bias is taken off as their mean over the recording's first --rest-s seconds (the tracker
seeds its filters' bias from the zero pose the same way).

With --growing the windows are what a window filled from the start sees: [start, start + step],
[start, start + 2 step], ... until they are --window-s long, then they slide.

  scripts/rig_axis_check.py RECORDING.csv [--window-s 12.5] [--step-s 2.5] [--start-s T] [--end-s T]
                            [--growing] [--rest-s 0.45] [--json FILE]
Needs numpy (python3-numpy). Exit codes: 0 ok, 2 usage or input error.
"""

import argparse
import json
import math
import os
import sys

import numpy as np


def fail(message):
    print(f"rig_axis_check.py: {message}", file=sys.stderr)
    sys.exit(2)


def read_recording(path):
    try:
        with open(path) as f:
            lines = [(number, line) for number, line in enumerate(f, start=1) if not line.startswith("#")]
    except OSError as e:
        fail(f"{path}: {e.strerror}")
    if not lines:
        fail(f"{path}: no header line")
    header_line, header_text = lines[0]
    header = header_text.strip().split(",")
    need = ["t", "flexion_true_deg", "pronation_true_deg"] + [f"gyr{i}_{a}" for i in (1, 2) for a in "xyz"]
    for name in need:
        if name not in header:
            fail(f"{path}: line {header_line}: no column '{name}'")
    index = {name: header.index(name) for name in need}
    rows = []
    for number, line in lines[1:]:
        cells = line.strip().split(",")
        row = []
        for name in need:
            column = index[name] + 1
            try:
                row.append(float(cells[index[name]]))
            except IndexError:
                fail(f"{path}: line {number}, column {column} ({name}): missing")
            except ValueError:
                fail(f"{path}: line {number}, column {column} ({name}): not a number: '{cells[index[name]]}'")
        rows.append(row)
    data = np.array(rows)
    return {name: data[:, k] for k, name in enumerate(need)}


def read_reference(path):
    ref_path = os.path.splitext(path)[0] + ".ref.json"
    try:
        with open(ref_path) as f:
            ref = json.load(f)
    except (OSError, ValueError) as e:
        fail(f"{ref_path}: {e}")
    try:
        return {
            "axis1_optical": np.array(ref["axis1_optical"], float),
            "axis2_optical": np.array(ref["axis2_optical"], float),
            "R0": np.array(ref["R0_optical"], float).reshape(3, 3),
            "Q1": np.array(ref["imu_optical_alignment"]["imu1"]["Q"], float).reshape(3, 3),
            "Q2": np.array(ref["imu_optical_alignment"]["imu2"]["Q"], float).reshape(3, 3),
            "axis1_imu": unit(np.array(ref["axis1_imu_est"], float)),
            "axis2_imu": unit(np.array(ref["axis2_imu_est"], float)),
            "lag_s": float(ref["sync"]["aligned_relative_vs_optical_relative"]["best_lag_ms"]) / 1000.0,
        }
    except (KeyError, TypeError, ValueError) as e:
        fail(f"{ref_path}: not a RING reference with optical axes and IMU alignments ({e!r} missing or wrong)")


def unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def skew(v):
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def rotation(axis, angle_rad):
    """Rodrigues: rotations about one axis (3,) by many angles (n,) -> (n, 3, 3)."""
    k = skew(np.broadcast_to(axis, angle_rad.shape + (3,)))
    s = np.sin(angle_rad)[:, None, None]
    c = np.cos(angle_rad)[:, None, None]
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


def rotation_vector(m):
    """Log map of rotation matrices (n, 3, 3) -> (n, 3); fine away from 180 degrees."""
    cos_angle = np.clip((np.trace(m, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos_angle)
    w = np.stack([m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]], -1)
    s = np.sin(angle)
    scale = np.where(s > 1e-9, angle / np.maximum(2.0 * s, 1e-300), 0.5)
    return w * scale[:, None]


def from_spherical(p):
    return np.array([math.sin(p[0]) * math.cos(p[1]), math.sin(p[0]) * math.sin(p[1]), math.cos(p[0])])


def to_spherical(v):
    v = unit(v)
    return [math.acos(max(-1.0, min(1.0, v[2]))), math.atan2(v[1], v[0])]


def constraint_residual(params, relative, gyr1, gyr2):
    flexion_axis = from_spherical(params[:2])
    pronation_axis = from_spherical(params[2:])
    relative_rate = -gyr1 + np.einsum("nij,nj->ni", relative, gyr2)
    normal = np.cross(flexion_axis, relative @ pronation_axis)
    return np.einsum("ni,ni->n", relative_rate, normal) / np.linalg.norm(normal, axis=1)


def fit_axes(relative, gyr1, gyr2, start_flexion, start_pronation, iterations=30):
    """Gauss-Newton with a numerical Jacobian on the two axes' spherical angles."""
    p = np.array(to_spherical(start_flexion) + to_spherical(start_pronation))
    for _ in range(iterations):
        e = constraint_residual(p, relative, gyr1, gyr2)
        jacobian = np.empty((e.size, 4))
        for k in range(4):
            dp = np.zeros(4)
            dp[k] = 1e-6
            jacobian[:, k] = (constraint_residual(p + dp, relative, gyr1, gyr2) - e) / 1e-6
        step, *_ = np.linalg.lstsq(jacobian, -e, rcond=None)
        p += step
        if np.linalg.norm(step) < 1e-10:
            break
    flexion_axis, pronation_axis = from_spherical(p[:2]), from_spherical(p[2:])
    return flexion_axis, pronation_axis, constraint_residual(p, relative, gyr1, gyr2)


def decompose(relative_from_zero, flexion_axis, pronation_axis_at_zero, start_rad, iterations=20):
    """Angles (theta1, theta2) with Rot(a, theta1) Rot(c, theta2) closest to D (n, 3, 3), per sample,
    by Gauss-Newton on the rotation vector of the mismatch, from start_rad (n, 2)."""
    theta = start_rad.copy()
    for _ in range(iterations):
        def mismatch(th):
            model = rotation(flexion_axis, th[:, 0]) @ rotation(pronation_axis_at_zero, th[:, 1])
            return rotation_vector(model @ np.transpose(relative_from_zero, (0, 2, 1)))
        r = mismatch(theta)
        jac = np.empty(r.shape + (2,))
        for k in range(2):
            dt = np.zeros_like(theta)
            dt[:, k] = 1e-6
            jac[:, :, k] = (mismatch(theta + dt) - r) / 1e-6
        jt_j = np.einsum("nik,nil->nkl", jac, jac)
        jt_r = np.einsum("nik,ni->nk", jac, r)
        theta -= np.linalg.solve(jt_j + 1e-12 * np.eye(2), jt_r[..., None])[..., 0]
    return theta


def angle_deg(u, v):
    return math.degrees(math.acos(min(1.0, abs(float(np.dot(unit(u), unit(v)))))))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recording")
    parser.add_argument("--window-s", type=float, default=12.5, help="window length [s] (12.5: M = 500 at 40 Hz)")
    parser.add_argument("--step-s", type=float, default=2.5, help="window step [s]")
    parser.add_argument("--start-s", type=float, help="first window start [s] (default: the first truth motion)")
    parser.add_argument("--end-s", type=float, help="last window end [s] (default: the end)")
    parser.add_argument("--growing", action="store_true",
                        help="windows grow from the start by --step-s until --window-s long, then slide")
    parser.add_argument("--rest-s", type=float, default=0.45, help="gyro bias = the mean over [0, REST) s")
    parser.add_argument("--json", help="also write the rows as JSON (never overwrites)")
    args = parser.parse_args()
    if args.window_s <= 0 or args.step_s <= 0 or args.rest_s <= 0:
        fail("--window-s, --step-s and --rest-s must be > 0")

    data = read_recording(args.recording)
    ref = read_reference(args.recording)
    t = data["t"]
    gyr1 = np.column_stack([data[f"gyr1_{a}"] for a in "xyz"])
    gyr2 = np.column_stack([data[f"gyr2_{a}"] for a in "xyz"])
    rest = t < t[0] + args.rest_s
    gyr1 = gyr1 - gyr1[rest].mean(axis=0)
    gyr2 = gyr2 - gyr2[rest].mean(axis=0)

    # Truth at t - lag, as rig_report.py reads it.
    flexion_rad = np.radians(np.interp(t - ref["lag_s"], t, data["flexion_true_deg"]))
    pronation_rad = np.radians(np.interp(t - ref["lag_s"], t, data["pronation_true_deg"]))
    optical = rotation(ref["axis1_optical"], flexion_rad) @ ref["R0"] @ rotation(ref["axis2_optical"], pronation_rad)
    relative = ref["Q1"] @ optical @ ref["Q2"].T
    zero = ref["Q1"] @ ref["R0"] @ ref["Q2"].T  # the truth's zero (angles 0 at the first sample)
    relative_from_zero = relative @ zero.T

    start = args.start_s
    if start is None:
        moving = np.abs(np.gradient(data["flexion_true_deg"], t)) + np.abs(np.gradient(data["pronation_true_deg"], t)) > 5.0
        start = float(t[np.argmax(moving)]) if moving.any() else float(t[0])
    end = args.end_s if args.end_s is not None else float(t[-1])
    rows = []
    print(f"# {os.path.basename(args.recording)}: gyro constraint on the optical R(1<-2), windows of "
          f"{args.window_s:g} s every {args.step_s:g} s")
    print("| window [s] | RMS e [rad/s] | ratio | flexion axis off [°] | pronation axis off [°] | "
          "flexion error [° RMS] | pronation error [° RMS] |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    windows = []
    w1 = start + (args.step_s if args.growing else args.window_s)
    while w1 <= end + 1e-9:
        windows.append((max(start, w1 - args.window_s), w1))
        w1 += args.step_s
    for w0, w1 in windows:
        w = (t >= w0) & (t < w1)
        flexion_axis, pronation_axis, e = fit_axes(relative[w], gyr1[w], gyr2[w], ref["axis1_imu"], ref["axis2_imu"])
        if np.dot(flexion_axis, ref["axis1_imu"]) < 0:
            flexion_axis = -flexion_axis
        if np.dot(pronation_axis, ref["axis2_imu"]) < 0:
            pronation_axis = -pronation_axis
        relative_rate = -gyr1[w] + np.einsum("nij,nj->ni", relative[w], gyr2[w])
        rms_e = float(np.sqrt(np.mean(e ** 2)))
        ratio = rms_e / float(np.sqrt(np.mean(np.sum(relative_rate ** 2, axis=1))))
        truth = np.column_stack([flexion_rad[w], pronation_rad[w]])
        angles = decompose(relative_from_zero[w], flexion_axis, zero @ pronation_axis, truth)
        reference_angles = decompose(relative_from_zero[w], ref["axis1_imu"], zero @ ref["axis2_imu"], truth)
        error = np.degrees(angles - reference_angles)
        row = {
            "window_s": [round(w0, 3), round(w1, 3)],
            "rms_e_rad_s": rms_e,
            "residual_ratio": ratio,
            "flexion_axis_off_deg": angle_deg(flexion_axis, ref["axis1_imu"]),
            "pronation_axis_off_deg": angle_deg(pronation_axis, ref["axis2_imu"]),
            "flexion_error_rms_deg": float(np.sqrt(np.mean(error[:, 0] ** 2))),
            "pronation_error_rms_deg": float(np.sqrt(np.mean(error[:, 1] ** 2))),
        }
        rows.append(row)
        print(f"| {w0:.1f}–{w1:.1f} | {rms_e:.3f} | {ratio:.3f} | {row['flexion_axis_off_deg']:.1f} | "
              f"{row['pronation_axis_off_deg']:.1f} | {row['flexion_error_rms_deg']:.2f} | "
              f"{row['pronation_error_rms_deg']:.2f} |")
    if args.json:
        try:
            with open(args.json, "x") as f:
                json.dump({"recording": args.recording, "rows": rows}, f, indent=1)
        except OSError as e:
            fail(f"{args.json}: {e.strerror} (never overwritten)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
