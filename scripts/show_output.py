#!/usr/bin/env python3
"""Prints every 2 s of an elbow-replay output CSV as a compact table, next to the truth if given."""
import csv
import sys


def main() -> int:
    if len(sys.argv) not in (2, 3):
        print("usage: show_output.py OUTPUT.csv [RECORDING.csv]", file=sys.stderr)
        return 2
    truth = {}
    if len(sys.argv) == 3:
        with open(sys.argv[2], newline="") as f:
            rows = (line for line in f if not line.startswith("#"))
            for row in csv.DictReader(rows):
                if "flexion_true_deg" in row:
                    truth[row["t"]] = (row["flexion_true_deg"], row["pronation_true_deg"])
    with open(sys.argv[1], newline="") as f:
        reader = csv.DictReader(f)
        header = f"{'t [s]':>7} {'state':<12} {'flex':>7} {'pron':>7} {'carry':>6} {'quality':>7}"
        if truth:
            header += f" {'flex_true':>9} {'pron_true':>9}"
        header += "  flexion axis (IMU1)      pronation axis (IMU2)"
        print(header)
        next_t = 0.0
        for row in reader:
            t = float(row["t"])
            if t + 1e-9 < next_t:
                continue
            next_t = t + 2.0
            def cell(key, width, fmt="{:.1f}"):
                value = row.get(key, "")
                return (fmt.format(float(value)) if value else "-").rjust(width)
            line = (f"{t:7.2f} {row['state']:<12} {cell('flexion_deg', 7)} {cell('pronation_deg', 7)}"
                    f" {cell('carrying_deg', 6)} {cell('quality', 7, '{:.2f}')}")
            if truth:
                tf, tp = truth.get(row["t"], ("", ""))
                line += f" {float(tf):9.1f} {float(tp):9.1f}" if tf else f" {'-':>9} {'-':>9}"
            axes = []
            for prefix in ("axis1", "axis2"):
                comps = [row.get(f"{prefix}_{c}", "") for c in "xyz"]
                axes.append("(" + ", ".join(f"{float(c):+.3f}" for c in comps) + ")" if all(comps) else "-")
            line += f"  {axes[0]:<24} {axes[1]}"
            print(line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
