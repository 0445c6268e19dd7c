#!/usr/bin/env python3
"""Times elbowcal.track() and OrientationFilter (run, update) on a simulated recording against the
built elbow-replay on the same file (docs/python.md, "Speed"). Best of 3 runs each.

  PYTHONPATH=build/host-release/python python3 python/examples/benchmark.py build/host-release/tools [--duration 600]
"""
import argparse
import os
import pathlib
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "tests"))
from recording_csv import read_recording  # noqa: E402

import elbowcal  # noqa: E402


def best_of(n, fn):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("bin", help="the directory with elbow-sim and elbow-replay")
    ap.add_argument("--duration", type=float, default=600.0)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        rec = os.path.join(tmp, "rec.csv")
        subprocess.run([os.path.join(args.bin, "elbow-sim"), "-o", rec, "--duration", str(args.duration), "--seed", "1"],
                       check=True, capture_output=True)
        r = read_recording(rec)
        n = len(r["t"])

        def replay():
            out = os.path.join(tmp, "out.csv")
            if os.path.exists(out):
                os.unlink(out)
            subprocess.run([os.path.join(args.bin, "elbow-replay"), rec, "-o", out, "--quiet"], check=True,
                           capture_output=True)

        t_replay = best_of(3, replay)
        t_track = best_of(3, lambda: elbowcal.track(r["t"], r["gyr1"], r["acc1"], r["gyr2"], r["acc2"], r["mag1"],
                                                    r["mag2"]))
        t_run = best_of(3, lambda: elbowcal.OrientationFilter(100.0).run(r["gyr1"], r["acc1"], r["mag1"]))

        def updates():
            f = elbowcal.OrientationFilter(100.0)
            for g, a, m in zip(r["gyr1"], r["acc1"], r["mag1"]):
                f.update(g, a, m)

        t_update = best_of(3, updates)
    print(f"{n} rows ({args.duration:g} s at 100 Hz)")
    print(f"elbow-replay (reads and writes the CSV): {t_replay:.3f} s, {1e6 * t_replay / n:.2f} us/row")
    print(f"elbowcal.track (arrays in memory):       {t_track:.3f} s, {1e6 * t_track / n:.2f} us/row")
    print(f"OrientationFilter.run (9D):              {t_run:.4f} s, {1e6 * t_run / n:.3f} us/sample")
    print(f"OrientationFilter.update loop (9D):      {t_update:.3f} s, {1e6 * t_update / n:.2f} us/sample")


if __name__ == "__main__":
    main()
