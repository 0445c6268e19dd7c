#!/usr/bin/env python3
"""The worked example of docs/python.md: load a recording with numpy, track it with elbowcal, print
the angle RMSE against the truth columns (when the recording has them) and the range of motion, and
optionally plot the angles.

  PYTHONPATH=build/host-release/python python3 python/examples/track_recording.py RECORDING.csv [--plot FIG.png]
  ... track_recording.py --sim build/host-release/tools/elbow-sim [--plot FIG.png]   (a simulated wearer)
"""
import argparse
import io
import os
import subprocess
import sys
import tempfile

import numpy as np

import elbowcal


def load_recording(path):
    """The recording CSV (docs/recording-format.md) as a numpy structured array: '#' lines skipped,
    columns by the header's names, empty cells NaN."""
    with open(path) as f:
        lines = [line for line in f if not line.lstrip().startswith("#")]
    return np.genfromtxt(io.StringIO("".join(lines)), delimiter=",", names=True, dtype=np.float64)


def vectors(data, prefix):
    """The (N, 3) array of columns prefix_x, prefix_y, prefix_z, or None when absent."""
    names = [f"{prefix}_{axis}" for axis in "xyz"]
    if not all(n in data.dtype.names for n in names):
        return None
    return np.column_stack([data[n] for n in names])


def rmse_deg(estimate, truth, rows):
    """RMS of the wrapped error over the rows where both are finite [deg], and the row count."""
    use = rows & np.isfinite(estimate) & np.isfinite(truth)
    error = (estimate[use] - truth[use] + 180.0) % 360.0 - 180.0
    return (float(np.sqrt(np.mean(error ** 2))) if use.any() else float("nan")), int(use.sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("recording", nargs="?", help="recording CSV")
    ap.add_argument("--sim", metavar="ELBOW_SIM", help="simulate a 60 s recording with this elbow-sim instead")
    ap.add_argument("--side", default="right", choices=["left", "right"])
    ap.add_argument("--heading", default="auto", choices=["6d", "9d", "auto"])
    ap.add_argument("--plot", metavar="FIG", help="draw the angles to FIG (.png, .svg, .pdf; never overwritten)")
    args = ap.parse_args()
    if bool(args.recording) == bool(args.sim):
        ap.error("give a recording CSV or --sim ELBOW_SIM")
    if args.plot and os.path.exists(args.plot):
        sys.exit(f"track_recording: {args.plot} exists; never overwritten")

    with tempfile.TemporaryDirectory() as tmp:
        path = args.recording
        if args.sim:
            path = os.path.join(tmp, "sim.csv")
            subprocess.run([args.sim, "-o", path, "--duration", "60", "--seed", "1", "--side", args.side],
                           check=True, capture_output=True)
        data = load_recording(path)

    result = elbowcal.track(data["t"], vectors(data, "gyr1"), vectors(data, "acc1"), vectors(data, "gyr2"),
                            vectors(data, "acc2"), vectors(data, "mag1"), vectors(data, "mag2"),
                            side=args.side, heading=args.heading, nonfinite="skip")
    s = result["summary"]
    print(f"{s['samples']} samples at {s['sample_rate_hz']:.1f} Hz, heading {s['heading']}, final state "
          f"{s['final_state']} (quality {s['final_quality']:.3f})")
    if s["converged"]:
        print(f"axes converged at t = {s['converged_t_s']:.2f} s "
              f"({s['converged_after_onset_s']:.2f} s after motion onset)")
    else:
        print("axes not converged: no angles")

    tracking = result["state"] == "tracking"
    for angle in ("flexion", "pronation"):
        truth_name = f"{angle}_true_deg"
        if truth_name in data.dtype.names:
            rmse, rows = rmse_deg(result[f"{angle}_deg"], data[truth_name], tracking)
            print(f"{angle} RMSE {rmse:.3f} deg over {rows} tracking rows")

    rom = s["rom"]
    for angle in ("flexion", "pronation"):
        if rom[f"{angle}_rows"]:
            print(f"{angle}: {rom[f'{angle}_min_deg']:.1f} .. {rom[f'{angle}_max_deg']:.1f} deg "
                  f"(range {rom[f'{angle}_range_deg']:.1f}; 5th-95th percentile {rom[f'{angle}_p5_deg']:.1f} .. "
                  f"{rom[f'{angle}_p95_deg']:.1f})")
        else:
            print(f"{angle}: no angles")
    print(f"tracking {rom['tracking_s']:.1f} s; {rom['flexion_repetitions']} flexion repetitions "
          f"(peaks of {rom['repetition_prominence_deg']:g} deg prominence)")

    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(9, 4.5))
        for angle, color in (("flexion", "tab:blue"), ("pronation", "tab:orange")):
            ax.plot(result["t"], result[f"{angle}_deg"], color=color, label=angle)
            if f"{angle}_true_deg" in data.dtype.names:
                ax.plot(data["t"], data[f"{angle}_true_deg"], color=color, linestyle="--", linewidth=0.8,
                        label=f"{angle} (truth)")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("angle [deg]")
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.18), ncol=4, frameon=False)  # below: no overlap
        fig.tight_layout()
        with open(args.plot, "xb") as f:  # exclusive: never overwrite
            fig.savefig(f, format=os.path.splitext(args.plot)[1].lstrip(".") or "png")
        print(f"figure: {args.plot}")


if __name__ == "__main__":
    main()
