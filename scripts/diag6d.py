#!/usr/bin/env python3
"""Where does a 6D run's angle error come from? Reads a recording with truth columns (elbow-sim) and
the elbow-replay output for it, and prints a timeline plus a split of the pronation error.

    build/host-release/tools/elbow-sim -o /tmp/r.csv --seed 3 --no-mag
    build/host-release/tools/elbow-replay /tmp/r.csv -o /tmp/o.csv --heading 6d
    python3 scripts/diag6d.py /tmp/r.csv /tmp/o.csv [--step 1.0]

Timeline (one row per --step seconds): state, hold, flexion / pronation / carrying error, the output
axes' errors against the truth axes, the heading offset delta and its rating. Summary, over the
tracking rows from 10 s after motion onset: the pronation error's mean (a constant offset: the zero
pose, i.e. the delta it was given) and what remains, and its regression on delta's deviation from
its median (a pronation error that follows delta: delta is wrong while the filters' relative
heading is not changing that fast). The true delta is not in the recording (it is the difference of
the two filters' heading errors); scripts/diag6d_truth.cpp prints it from an in-process run.
No numpy needed.
"""
import argparse
import csv
import math
import sys


def read_csv(path):
    with open(path) as f:
        lines = [line for line in f if not line.startswith("#")]
    return list(csv.DictReader(lines))


def num(row, key):
    try:
        return float(row[key])
    except (KeyError, TypeError, ValueError):
        return float("nan")


def axis_error_deg(row, prefix, truth):
    v = [num(row, f"{prefix}_{c}") for c in "xyz"]
    if any(math.isnan(x) for x in v) or truth is None:
        return float("nan")
    dot = abs(sum(a * b for a, b in zip(v, truth)))
    cross = math.sqrt(max(0.0, sum(a * a for a in v) * sum(b * b for b in truth) - dot * dot))
    return math.degrees(math.atan2(cross, dot))


def wrap_deg(x):
    return (x + 180.0) % 360.0 - 180.0


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording")
    ap.add_argument("output")
    ap.add_argument("--step", type=float, default=1.0, help="timeline row spacing [s]")
    args = ap.parse_args()
    rec = read_csv(args.recording)
    out = read_csv(args.output)
    if len(rec) != len(out):
        print(f"diag6d.py: {len(rec)} recording rows but {len(out)} output rows", file=sys.stderr)
        return 1
    ta = tb = None
    if "flexion_axis_true_x" in rec[0]:
        ta = [num(rec[0], f"flexion_axis_true_{c}") for c in "xyz"]
        tb = [num(rec[0], f"pronation_axis_true_{c}") for c in "xyz"]

    # Motion onset: first row after the start with a gyro rate above 0.2 rad/s on either IMU.
    onset = None
    for r in rec:
        w = max(math.sqrt(sum(num(r, f"gyr{i}_{c}") ** 2 for c in "xyz")) for i in (1, 2))
        if w > 0.2:
            onset = num(r, "t")
            break
    print(f"motion onset ~ {onset:.2f} s" if onset is not None else "no motion found")
    print(" t[s]  state        hold            e_flex  e_pro  carry | ax_err flex  pro | delta[deg] rating")
    next_t = 0.0
    rows = []
    for r, o in zip(rec, out):
        t = num(r, "t")
        e_f = num(o, "flexion_deg") - num(r, "flexion_true_deg")
        e_p = num(o, "pronation_deg") - num(r, "pronation_true_deg")
        d = num(o, "heading_offset_deg")
        rating = num(o, "heading_rating")
        ea = axis_error_deg(o, "axis1", ta)
        eb = axis_error_deg(o, "axis2", tb)
        rows.append((t, o["state"], e_f, e_p, d, rating))
        if t + 1e-9 >= next_t:
            next_t += args.step
            print(f"{t:6.1f} {o['state']:12s} {o.get('hold', ''):15s} {e_f:6.2f} {e_p:6.2f} {num(o, 'carrying_deg'):6.2f} |"
                  f" {ea:6.2f} {eb:6.2f} | {d:9.2f} {rating:5.2f}")

    if onset is None:
        return 0
    settled = [x for x in rows if x[1] == "tracking" and x[0] >= onset + 10.0 and not math.isnan(x[3])]
    if not settled:
        print("no tracking rows 10 s after onset")
        return 0
    ep = [x[3] for x in settled]
    mean = sum(ep) / len(ep)
    rmse = math.sqrt(sum(e * e for e in ep) / len(ep))
    rest = math.sqrt(sum((e - mean) ** 2 for e in ep) / len(ep))
    ds = sorted(x[4] for x in settled)
    med = ds[len(ds) // 2]
    dd = [wrap_deg(x[4] - med) for x in settled]
    sdd = sum(v * v for v in dd)
    slope = sum(v * (e - mean) for v, e in zip(dd, ep)) / sdd if sdd > 0 else 0.0
    explained = math.sqrt(sum((slope * v) ** 2 for v in dd) / len(dd))
    print(f"\npronation error after onset + 10 s: RMSE {rmse:.2f} deg = mean {mean:+.2f} (zero pose / its delta)"
          f" and {rest:.2f} around it")
    print(f"  regression on delta - median(delta) ({med:.2f} deg): slope {slope:+.2f}, explains {explained:.2f} deg RMS"
          f" (delta spread {math.sqrt(sdd / len(dd)):.2f} deg RMS)")
    ef = [x[2] for x in settled]
    print(f"flexion error: RMSE {math.sqrt(sum(e * e for e in ef) / len(ef)):.2f} deg, mean {sum(ef) / len(ef):+.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
