#!/usr/bin/env python3
"""scripts/rig_axis_check.py on synthetic RING-style recordings whose gyros come from a known 2-DoF joint.

- Gyros made with the reference axes: every window finds them (< 0.05 deg), residual ~0, angle errors ~0.
- A .ref.json whose stated pronation axis (`axis2_imu_est`, also the fit's start) is 10 deg from the
  joint's: the check reports that offset (it fits the gyros, it does not echo the reference) and non-zero
  angle errors.
- A recording without the reference fields fails with exit 2 and names the file.
"""

import json
import os
import subprocess
import sys
import tempfile
import unittest

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
SCRIPT = os.path.normpath(os.path.join(HERE, "..", "..", "scripts", "rig_axis_check.py"))
sys.path.insert(0, os.path.dirname(SCRIPT))
import rig_axis_check as check  # noqa: E402


def rot(axis, angle):
    return check.rotation(np.asarray(axis, float) / np.linalg.norm(axis), np.atleast_1d(angle))[0]


def write_recording(folder, name, stated_tilt_deg=0.0, rate_hz=40.0, duration_s=30.0):
    """Optical frames rotated against the IMUs by Q1, Q2; the joint Rot(ax1, f) R0 Rot(ax2, p)."""
    ax1 = np.array([0.98, 0.1, -0.17]); ax1 /= np.linalg.norm(ax1)
    ax2 = np.array([0.05, 0.99, 0.12]); ax2 /= np.linalg.norm(ax2)
    stated_ax2 = rot(np.cross(ax2, [1.0, 0.0, 0.0]), np.radians(stated_tilt_deg)) @ ax2
    r0 = rot([0.3, -0.5, 0.8], 0.4)
    q1 = rot([1.0, 2.0, -0.5], 0.7)
    q2 = rot([-0.4, 0.3, 1.0], -1.1)
    t = np.arange(int(duration_s * rate_hz)) / rate_hz
    # Still for the first second (the script takes the gyro bias from it), then faded in.
    ramp = np.clip((t - 1.0) / 2.0, 0.0, 1.0) ** 2
    flex = ramp * (np.radians(50.0) * np.sin(2 * np.pi * 0.31 * t) + np.radians(20.0) * np.sin(2 * np.pi * 0.83 * t + 1.0))
    pro = ramp * (np.radians(40.0) * np.sin(2 * np.pi * 0.47 * t + 0.5) + np.radians(15.0) * np.sin(2 * np.pi * 1.1 * t))
    flex_rate = np.gradient(flex, t)
    pro_rate = np.gradient(pro, t)
    # Segment 1 swings about all three axes.
    w1 = ramp[:, None] * np.column_stack([0.8 * np.sin(1.3 * t), 0.6 * np.cos(0.9 * t + 0.3), 0.5 * np.sin(0.7 * t + 1.1)])
    rows = []
    for k in range(t.size):
        s = rot(ax1, flex[k]) @ r0 @ rot(ax2, pro[k])
        w_rel = ax1 * flex_rate[k] + rot(ax1, flex[k]) @ r0 @ ax2 * pro_rate[k]  # spatial rate of s
        w2 = s.T @ (w1[k] + w_rel)
        g1, g2 = q1 @ w1[k], q2 @ w2
        rows.append([t[k], *g1, 0.0, 0.0, 9.81, *g2, 0.0, 0.0, 9.81,
                     np.degrees(flex[k]), np.degrees(pro[k])])
    path = os.path.join(folder, name + ".csv")
    with open(path, "w") as f:
        f.write("# synthetic\n")
        f.write("t,gyr1_x,gyr1_y,gyr1_z,acc1_x,acc1_y,acc1_z,gyr2_x,gyr2_y,gyr2_z,acc2_x,acc2_y,acc2_z,"
                "flexion_true_deg,pronation_true_deg\n")
        for r in rows:
            f.write(",".join(f"{v:.12g}" for v in r) + "\n")
    # The truth's angles are the model's angles (not zeroed: R0 is the relative orientation at 0,0).
    ref = {
        "axis1_optical": ax1.tolist(), "axis2_optical": ax2.tolist(), "R0_optical": r0.reshape(-1).tolist(),
        "imu_optical_alignment": {"imu1": {"Q": q1.reshape(-1).tolist()}, "imu2": {"Q": q2.reshape(-1).tolist()}},
        "axis1_imu_est": (q1 @ ax1).tolist(), "axis2_imu_est": (q2 @ stated_ax2).tolist(),
        "sync": {"aligned_relative_vs_optical_relative": {"best_lag_ms": 0.0}},
    }
    with open(os.path.join(folder, name + ".ref.json"), "w") as f:
        json.dump(ref, f)
    return path


def run(path, *args):
    with tempfile.TemporaryDirectory() as tmp:
        out = os.path.join(tmp, "rows.json")
        proc = subprocess.run([sys.executable, SCRIPT, path, "--json", out, *args], capture_output=True, text=True)
        rows = None
        if proc.returncode == 0:
            with open(out) as f:
                rows = json.load(f)["rows"]
    return proc, rows


class RigAxisCheck(unittest.TestCase):
    def test_gyros_of_the_reference_joint_give_the_reference_axes(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = write_recording(tmp, "exact")
            proc, rows = run(path, "--window-s", "10", "--step-s", "5")
        self.assertEqual(proc.returncode, 0, proc.stderr)
        self.assertGreaterEqual(len(rows), 3)
        for row in rows:
            self.assertLess(row["flexion_axis_off_deg"], 0.05, row)
            self.assertLess(row["pronation_axis_off_deg"], 0.05, row)
            self.assertLess(row["residual_ratio"], 0.01, row)
            self.assertLess(row["flexion_error_rms_deg"], 0.05, row)
            self.assertLess(row["pronation_error_rms_deg"], 0.05, row)

    def test_a_reference_axis_other_than_the_joints_is_reported_off(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = write_recording(tmp, "stated_off", stated_tilt_deg=10.0)
            proc, rows = run(path, "--window-s", "10", "--step-s", "5")
        self.assertEqual(proc.returncode, 0, proc.stderr)
        for row in rows:
            self.assertAlmostEqual(row["pronation_axis_off_deg"], 10.0, delta=0.05, msg=row)
            self.assertLess(row["residual_ratio"], 0.01, row)
            self.assertGreater(row["flexion_error_rms_deg"] + row["pronation_error_rms_deg"], 0.5, row)

    def test_a_recording_without_optical_axes_fails_naming_the_file(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = write_recording(tmp, "bare")
            ref_path = os.path.join(tmp, "bare.ref.json")
            with open(ref_path) as f:
                ref = json.load(f)
            del ref["R0_optical"]
            with open(ref_path, "w") as f:
                json.dump(ref, f)
            proc, _ = run(path)
        self.assertEqual(proc.returncode, 2)
        self.assertIn("bare.ref.json", proc.stderr)
        self.assertIn("R0_optical", proc.stderr)


class RigAxisCheckBadInput(unittest.TestCase):
    def test_a_bad_cell_is_named_by_file_line_and_column(self):
        with tempfile.TemporaryDirectory() as tmp:
            path = write_recording(tmp, "badcell")
            with open(path) as f:
                lines = f.readlines()
            cells = lines[5].split(",")
            cells[2] = "x"  # gyr1_y of the fourth data row: file line 6
            lines[5] = ",".join(cells)
            with open(path, "w") as f:
                f.writelines(lines)
            proc, _ = run(path)
        self.assertEqual(proc.returncode, 2)
        self.assertIn("badcell.csv: line 6, column 3 (gyr1_y): not a number", proc.stderr)


if __name__ == "__main__":
    unittest.main()
