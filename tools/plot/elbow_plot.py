#!/usr/bin/python3
"""elbow-plot: figures and a range-of-motion report from an elbow-replay output CSV (docs/plot.md).

  elbow-plot OUTPUT.csv [RECORDING.csv] -o FIG.png|.svg|.pdf [--summary SUMMARY.json]
  elbow-plot --report OUTPUT.csv [RECORDING.csv] -o REPORT.pdf [--summary SUMMARY.json]

The figure: the flexion axis (IMU1 frame) and the pronation axis (IMU2 frame) over time with t = 0 at
motion onset, the true axes dashed where the recording has them (sign-aligned to the final estimate);
the flexion and pronation angles, with truth; the heading offset coloured by its source; the state as a
band with the quality over it; the zero-pose and convergence times as vertical lines.
--report: one page with the same figure and the range-of-motion table (rom_stats, count_repetitions).
Exit status: 0 written, 1 bad input or an existing output file, 2 usage.
"""
import argparse
import csv
import json
import math
import os
import sys

try:
    import numpy as np
except ImportError:  # pragma: no cover - the message is the point
    sys.exit("elbow-plot: needs numpy and matplotlib (Debian: python3-numpy python3-matplotlib; "
             "scripts/install-deps.sh installs them)")

# Motion onset from the recording: the first row after the output leaves `zeroing` where either IMU's
# gyro magnitude exceeds this. 0.2 rad/s = 11.5 deg/s: above a constant bias of 5 deg/s (which the zero
# pose tolerates) plus noise, below any deliberate movement.
ONSET_GYRO_RAD_S = 0.2
# A flexion repetition is a peak of the flexion angle with at least this prominence (the peak's height
# above the higher of the two lowest points between it and the nearest higher sample on either side,
# or the edge of its run of rows with angles): a rise of this much, then a fall of this much.
REPETITION_PROMINENCE_DEG = 20.0

OUTPUT_REQUIRED = ["t", "flexion_deg", "pronation_deg", "axis1_x", "axis1_y", "axis1_z",
                   "axis2_x", "axis2_y", "axis2_z", "state", "quality"]
OUTPUT_NUMERIC = ["t", "flexion_deg", "pronation_deg", "axis1_x", "axis1_y", "axis1_z",
                  "axis2_x", "axis2_y", "axis2_z", "quality", "heading_offset_deg"]
RECORDING_NUMERIC = ["t", "gyr1_x", "gyr1_y", "gyr1_z", "gyr2_x", "gyr2_y", "gyr2_z",
                     "flexion_true_deg", "pronation_true_deg",
                     "flexion_axis_true_x", "flexion_axis_true_y", "flexion_axis_true_z",
                     "pronation_axis_true_x", "pronation_axis_true_y", "pronation_axis_true_z"]
STATE_COLOURS = {"zeroing": "#bdbdbd", "calibrating": "#fdd49e", "tracking": "#c7e9c0"}
AXIS_COLOURS = {"x": "tab:red", "y": "tab:green", "z": "tab:blue"}
TRUTH_COLOURS = {"x": "darkred", "y": "darkgreen", "z": "navy"}
SOURCE_COLOURS = {"constraint": "tab:blue", "magnetometer": "tab:purple"}


class InputError(Exception):
    """Bad input: the message names the file and, where it applies, the line."""


def read_csv(path, required, numeric):
    """Reads a CSV with optional leading '#' comment lines. Returns (columns, n_rows): numeric columns
    as float arrays (NaN for an empty cell), the others as lists of strings. Line numbers in errors are
    the file's own (comments counted)."""
    try:
        f = open(path, newline="", encoding="utf-8")
    except OSError as e:
        raise InputError(f"{path}: cannot read: {e.strerror}") from None
    with f:
        try:
            lines = f.readlines()
        except (OSError, UnicodeDecodeError) as e:
            raise InputError(f"{path}: cannot read: {e}") from None
    first = 0
    while first < len(lines) and lines[first].startswith("#"):
        first += 1
    if first == len(lines):
        raise InputError(f"{path}: no header row (empty file, or only comment lines)")
    reader = csv.reader(lines[first:])
    header = [h.strip() for h in next(reader)]
    missing = [c for c in required if c not in header]
    if missing:
        raise InputError(f"{path} line {first + 1}: header lacks required column(s) {', '.join(missing)}")
    index = {name: i for i, name in enumerate(header)}
    raw = {name: [] for name in header}
    for k, row in enumerate(reader):
        line = first + 2 + k
        if not row:
            continue
        if len(row) != len(header):
            raise InputError(f"{path} line {line}: {len(row)} cells, the header has {len(header)}")
        for name, i in index.items():
            raw[name].append((row[i].strip(), line))
    columns = {}
    for name, cells in raw.items():
        if name in numeric:
            values = np.empty(len(cells))
            for j, (cell, line) in enumerate(cells):
                if cell == "":
                    values[j] = math.nan
                    continue
                try:
                    values[j] = float(cell)
                except ValueError:
                    raise InputError(f"{path} line {line}: column {name}: '{cell}' is not a number") from None
            columns[name] = values
        else:
            columns[name] = [cell for cell, _ in cells]
    n = len(raw[header[0]])
    if n == 0:
        raise InputError(f"{path}: no data rows after the header")
    if np.isnan(columns["t"]).any():
        j = int(np.flatnonzero(np.isnan(columns["t"]))[0])
        raise InputError(f"{path} line {raw['t'][j][1]}: column t is empty")
    return columns, n


# --- Range of motion ------------------------------------------------------------------------------

def runs(mask):
    """(start, stop) index pairs of the runs of True in a boolean array."""
    mask = np.asarray(mask, dtype=bool)
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def peak_prominences(x):
    """Indices and prominences of the local maxima of a 1-D array (a plateau counts once, at its
    middle). Prominence: the peak minus the higher of the minima of x between the peak and the nearest
    strictly higher sample on each side (or the array's end)."""
    x = np.asarray(x, dtype=float)
    peaks, proms = [], []
    n = len(x)
    i = 1
    while i < n - 1:
        if x[i - 1] < x[i]:
            j = i
            while j + 1 < n and x[j + 1] == x[i]:
                j += 1
            if j + 1 < n and x[j + 1] < x[i]:
                peak = (i + j) // 2
                left = i - 1
                left_min = x[i]
                while left >= 0 and x[left] <= x[i]:
                    left_min = min(left_min, x[left])
                    left -= 1
                right = j + 1
                right_min = x[i]
                while right < n and x[right] <= x[i]:
                    right_min = min(right_min, x[right])
                    right += 1
                peaks.append(peak)
                proms.append(x[i] - max(left_min, right_min))
            i = j + 1
        else:
            i += 1
    return np.array(peaks, dtype=int), np.array(proms, dtype=float)


def count_repetitions(flexion_deg, prominence_deg=REPETITION_PROMINENCE_DEG):
    """Flexion repetitions: a rise of at least prominence_deg from the lowest point since the last
    repetition, then a fall of at least prominence_deg before a higher sample (the peaks of that
    prominence; equal peaks without such a dip between them count once). Each run of rows with an
    angle is counted separately (NaN = no angle; a gap ends a run). The same rule as the C++
    RangeOfMotion (core/include/elbowcal/range_of_motion.hpp). Returns (count, indices of the peaks)."""
    flexion_deg = np.asarray(flexion_deg, dtype=float)
    found = []
    for start, stop in runs(~np.isnan(flexion_deg)):
        low = flexion_deg[start]
        high = None  # the pending peak once the rise was seen
        high_at = start
        for i in range(start + 1, stop):
            v = flexion_deg[i]
            if high is None:
                low = min(low, v)
                if v - low >= prominence_deg:
                    high, high_at = v, i
            elif v > high:
                high, high_at = v, i
            elif high - v >= prominence_deg:
                found.append(int(high_at))
                high, low = None, v
    return len(found), found


def sample_period(t):
    """Median time step of t (s); 0 for a single row."""
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.0


def rom_stats(t, flexion_deg, pronation_deg, state, prominence_deg=REPETITION_PROMINENCE_DEG):
    """The range-of-motion table: for flexion and pronation over the rows that have that angle, the
    minimum, maximum, range and 5th/95th percentiles (numpy's linear interpolation) in degrees (None
    without such rows); the time tracking and with angles (rows x the median sample period); the
    flexion repetitions."""
    t = np.asarray(t, dtype=float)
    dt = sample_period(t)
    out = {}
    for name, values in (("flexion", flexion_deg), ("pronation", pronation_deg)):
        v = np.asarray(values, dtype=float)
        v = v[~np.isnan(v)]
        out[f"{name}_rows"] = int(len(v))
        if len(v):
            out[f"{name}_min_deg"] = float(v.min())
            out[f"{name}_max_deg"] = float(v.max())
            out[f"{name}_range_deg"] = float(v.max() - v.min())
            out[f"{name}_p5_deg"] = float(np.percentile(v, 5))
            out[f"{name}_p95_deg"] = float(np.percentile(v, 95))
        else:
            for k in ("min", "max", "range", "p5", "p95"):
                out[f"{name}_{k}_deg"] = None
    with_angles = ~(np.isnan(np.asarray(flexion_deg, float)) & np.isnan(np.asarray(pronation_deg, float)))
    out["tracking_s"] = float(sum(1 for s in state if s == "tracking") * dt)
    out["with_angles_s"] = float(np.count_nonzero(with_angles) * dt)
    out["duration_s"] = float(len(t) * dt)
    count, _ = count_repetitions(flexion_deg, prominence_deg)
    out["flexion_repetitions"] = count
    out["repetition_prominence_deg"] = float(prominence_deg)
    return out


# --- Times ----------------------------------------------------------------------------------------

def first_index(mask):
    idx = np.flatnonzero(mask)
    return int(idx[0]) if len(idx) else None


def find_times(out, rec, summary):
    """Motion onset, zero pose and convergence in s (None when unknown), with where each came from."""
    t = out["t"]
    state = np.array(out["state"])
    times = {}
    left_zeroing = first_index(state != "zeroing")
    s = summary or {}
    if s.get("motion_started") and s.get("motion_onset_t_s") is not None:
        times["onset"] = (float(s["motion_onset_t_s"]), "summary")
    elif rec is not None and all(f"gyr{i}_{c}" in rec for i in (1, 2) for c in "xyz") and left_zeroing is not None:
        g1 = np.sqrt(sum(rec[f"gyr1_{c}"] ** 2 for c in "xyz"))
        g2 = np.sqrt(sum(rec[f"gyr2_{c}"] ** 2 for c in "xyz"))
        moving = (np.maximum(g1, g2) > ONSET_GYRO_RAD_S) & (rec["t"] >= t[left_zeroing])
        k = first_index(moving)
        times["onset"] = (float(rec["t"][k]), f"gyro > {ONSET_GYRO_RAD_S:g} rad/s") if k is not None else None
    else:
        times["onset"] = None
    if times.get("onset") is None:
        if left_zeroing is not None:
            times["onset"] = (float(t[left_zeroing]), "end of zeroing (no gyros to find onset)")
        else:
            times["onset"] = (float(t[0]), "first row (never left zeroing)")
    if s.get("zero_pose_taken") and s.get("zero_pose_t_s") is not None:
        times["zero"] = (float(s["zero_pose_t_s"]), "summary")
    elif left_zeroing is not None:
        times["zero"] = (float(t[left_zeroing]), "output: state leaves zeroing")
    else:
        times["zero"] = None
    if "converged" in s:
        times["converged"] = (float(s["converged_t_s"]), "summary") if s.get("converged") else None
    else:
        k = first_index(state == "tracking")
        times["converged"] = (float(t[k]), "output: first tracking row") if k is not None else None
    return times


def align_recording(out, rec):
    """Recording columns on the output's rows: by row when both have the same t, else interpolated."""
    t = out["t"]
    aligned = {}
    same = len(rec["t"]) == len(t) and np.allclose(rec["t"], t, atol=1e-6, rtol=0)
    for name, values in rec.items():
        if not isinstance(values, np.ndarray) or name == "t":
            continue
        if same:
            aligned[name] = values
        else:
            ok = ~np.isnan(values)
            aligned[name] = (np.interp(t, rec["t"][ok], values[ok], left=np.nan, right=np.nan)
                             if ok.sum() >= 2 else np.full(len(t), np.nan))
    return aligned


def sign_aligned_truth(est, truth):
    """The true axis (N x 3) times the sign that makes it agree with the last valid estimate."""
    valid = ~np.isnan(est).any(axis=1) & ~np.isnan(truth).any(axis=1)
    if not valid.any():
        return truth
    k = np.flatnonzero(valid)[-1]
    return truth * (-1.0 if float(np.dot(est[k], truth[k])) < 0 else 1.0)


# --- Drawing --------------------------------------------------------------------------------------

def draw(fig, out, rec, times, title):
    """The figure's panels on fig (a Figure or SubFigure). Returns the axes."""
    t0 = times["onset"][0]
    x = out["t"] - t0
    has_heading = "heading_offset_deg" in out and not np.isnan(out["heading_offset_deg"]).all()
    ratios = [2.2, 2.2, 2.6] + ([1.6] if has_heading else []) + [1.2]
    axes = fig.subplots(len(ratios), 1, sharex=True, gridspec_kw={"height_ratios": ratios})
    ax_f, ax_p, ax_a = axes[0], axes[1], axes[2]
    ax_h = axes[3] if has_heading else None
    ax_s = axes[-1]

    for ax, prefix, truth_prefix, label in ((ax_f, "axis1", "flexion_axis_true", "flexion axis\n(IMU1 frame)"),
                                            (ax_p, "axis2", "pronation_axis_true", "pronation axis\n(IMU2 frame)")):
        est = np.column_stack([out[f"{prefix}_{c}"] for c in "xyz"])
        # Estimates wide and light, truth thin, dashed and dark on top: both stay visible where they agree.
        for j, c in enumerate("xyz"):
            ax.plot(x, est[:, j], color=AXIS_COLOURS[c], lw=2.4, alpha=0.55, label=f"{c} estimated")
        if rec is not None and all(f"{truth_prefix}_{c}" in rec for c in "xyz"):
            truth = sign_aligned_truth(est, np.column_stack([rec[f"{truth_prefix}_{c}"] for c in "xyz"]))
            for j, c in enumerate("xyz"):
                ax.plot(x, truth[:, j], color=TRUTH_COLOURS[c], lw=1.1, ls="--", zorder=3, label=f"{c} true")
        ax.set_ylim(-1.08, 1.08)
        ax.set_ylabel(f"{label}\ncomponent [-]")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)

    ax_a.plot(x, out["flexion_deg"], color="tab:orange", lw=2.4, alpha=0.6, label="flexion")
    ax_a.plot(x, out["pronation_deg"], color="tab:cyan", lw=2.4, alpha=0.6, label="pronation")
    if rec is not None:
        for name, colour, label in (("flexion_true_deg", "saddlebrown", "flexion true"),
                                    ("pronation_true_deg", "darkslategray", "pronation true")):
            if name in rec:
                ax_a.plot(x, rec[name], color=colour, lw=1.0, ls="--", zorder=3, label=label)
    if np.isnan(out["flexion_deg"]).all() and np.isnan(out["pronation_deg"]).all():
        ax_a.text(0.5, 0.5, "no angles in the output (the axes did not converge)", transform=ax_a.transAxes,
                  ha="center", va="center", fontsize=11, color="0.3")
    ax_a.set_ylabel("angle [deg]")
    ax_a.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False)

    if ax_h is not None:
        h = out["heading_offset_deg"].copy()
        jumps = np.flatnonzero(np.abs(np.diff(h)) > 180.0)  # a wrap at +-180: break the line there
        h[jumps + 1] = np.nan
        sources = out.get("heading_source", ["?"] * len(h))
        src = np.array(sources)
        for name in sorted(set(sources)):
            hs = np.where(src == name, h, np.nan)
            ax_h.plot(x, hs, color=SOURCE_COLOURS.get(name, "tab:gray"), lw=1.4, label=f"from {name}")
        ax_h.set_ylabel("heading offset\n\u03b4 [deg]")
        ax_h.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=9, frameon=False,
                    title="heading source", title_fontsize=9)

    state = out["state"]
    dt = sample_period(out["t"])
    seen = set()
    for start, stop in state_runs(state):
        name = state[start]
        ax_s.axvspan(x[start], x[stop - 1] + dt, color=STATE_COLOURS.get(name, "#deebf7"), lw=0,
                     label=None if name in seen else f"state {name}")
        seen.add(name)
    ax_s.plot(x, out["quality"], color="black", lw=1.2, label="quality")
    ax_s.set_ylim(0, 1.05)
    ax_s.set_ylabel("quality [0-1]")
    ax_s.set_xlabel(f"time since motion onset [s]   (onset at t = {t0:.2f} s of the recording: {times['onset'][1]})")
    marks = []
    if times.get("zero"):
        marks.append((times["zero"][0] - t0, "0.35", f"zero pose {times['zero'][0] - t0:+.2f} s"))
    if times.get("converged"):
        marks.append((times["converged"][0] - t0, "darkgreen", f"converged {times['converged'][0] - t0:+.2f} s"))
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        for xm, colour, _ in marks:
            ax.axvline(xm, color=colour, lw=1.3, ls=":", zorder=4)
    # The marks in the bottom panel's legend (labels on the axes would collide with the curves).
    from matplotlib.lines import Line2D
    handles, _ = ax_s.get_legend_handles_labels()
    handles += [Line2D([], [], color=c, lw=1.3, ls=":", label=l) for _, c, l in marks]
    if not times.get("converged"):
        handles.append(Line2D([], [], lw=0, label="converged: never"))
    ax_s.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.25), fontsize=9, frameon=False)
    ax_f.set_title(title, loc="left", fontsize=11)
    ax_s.set_xlim(x[0], x[-1] + (dt if dt > 0 else 1.0))
    return axes


def state_runs(state):
    start = 0
    for i in range(1, len(state) + 1):
        if i == len(state) or state[i] != state[start]:
            yield start, i
            start = i


def fmt(v, spec="{:.1f}"):
    return "-" if v is None else spec.format(v)


def draw_report_table(fig, rom, times, out_path, rec_path):
    ax = fig.subplots()
    ax.axis("off")
    rows = []
    for name in ("flexion", "pronation"):
        rows.append([name, fmt(rom[f"{name}_min_deg"]), fmt(rom[f"{name}_max_deg"]),
                     fmt(rom[f"{name}_range_deg"]), fmt(rom[f"{name}_p5_deg"]), fmt(rom[f"{name}_p95_deg"]),
                     f"{rom[f'{name}_rows']}"])
    table = ax.table(cellText=rows, colLabels=["angle", "min [deg]", "max [deg]", "range [deg]",
                                                "5th pct [deg]", "95th pct [deg]", "rows"],
                     loc="upper center", cellLoc="center", bbox=[0.0, 0.45, 1.0, 0.5])
    table.auto_set_font_size(False)
    table.set_fontsize(10)
    conv = times.get("converged")
    lines = [
        f"time tracking: {rom['tracking_s']:.1f} s of {rom['duration_s']:.1f} s recorded; "
        f"with angles: {rom['with_angles_s']:.1f} s",
        f"flexion repetitions: {rom['flexion_repetitions']} (peaks of prominence >= "
        f"{rom['repetition_prominence_deg']:g} deg)",
        f"axes converged: {'t = %.2f s (%+.2f s after motion onset)' % (conv[0], conv[0] - times['onset'][0]) if conv else 'never'}",
        f"output: {out_path}" + (f"   recording: {rec_path}" if rec_path else ""),
    ]
    ax.text(0.0, 0.36, "\n".join(lines), transform=ax.transAxes, va="top", ha="left", fontsize=9.5,
            linespacing=1.5)
    ax.set_title("Range of motion (rows with angles)", loc="left", fontsize=11)


def main(argv=None):
    parser = argparse.ArgumentParser(
        prog="elbow-plot", description="Figures and a range-of-motion report from an elbow-replay output CSV "
        "(docs/plot.md). An existing output file is never overwritten.")
    parser.add_argument("output_csv", metavar="OUTPUT.csv", help="elbow-replay output")
    parser.add_argument("recording_csv", metavar="RECORDING.csv", nargs="?",
                        help="the recording it came from (truth columns, gyros for the motion onset)")
    parser.add_argument("-o", dest="figure", metavar="FIG", required=True,
                        help="figure to write: .png, .svg or .pdf")
    parser.add_argument("--report", action="store_true",
                        help="one page: the figure and the range-of-motion table (PDF for a record)")
    parser.add_argument("--summary", metavar="SUMMARY.json",
                        help="elbow-replay --summary-json file: onset, zero-pose and convergence times")
    parser.add_argument("--title", help="title over the figure (default: the output file's name)")
    args = parser.parse_args(argv)

    ext = os.path.splitext(args.figure)[1].lower()
    if ext not in (".png", ".svg", ".pdf"):
        parser.error(f"-o {args.figure}: the name must end in .png, .svg or .pdf")
    if os.path.lexists(args.figure):
        print(f"elbow-plot: {args.figure} exists; not overwriting it", file=sys.stderr)
        return 1
    try:
        out, _ = read_csv(args.output_csv, OUTPUT_REQUIRED, OUTPUT_NUMERIC)
        rec = None
        if args.recording_csv:
            rec_raw, _ = read_csv(args.recording_csv, ["t"], RECORDING_NUMERIC)
            rec = align_recording(out, rec_raw)
            onset_rec = rec_raw  # onset from the recording's own rows
        summary = None
        if args.summary:
            try:
                with open(args.summary, encoding="utf-8") as f:
                    summary = json.load(f)
            except OSError as e:
                raise InputError(f"{args.summary}: cannot read: {e.strerror}") from None
            except json.JSONDecodeError as e:
                raise InputError(f"{args.summary} line {e.lineno}: not JSON: {e.msg}") from None
    except InputError as e:
        print(f"elbow-plot: {e}", file=sys.stderr)
        return 1
    times = find_times(out, onset_rec if rec is not None else None, summary)

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    plt.rcParams.update({"font.size": 10, "axes.titlesize": 11, "svg.fonttype": "none"})
    title = args.title or os.path.basename(args.output_csv)
    if args.report:
        fig = plt.figure(figsize=(8.27, 11.69), layout="constrained")  # A4 portrait
        top, bottom = fig.subfigures(2, 1, height_ratios=[4.2, 1.0])
        draw(top, out, rec, times, f"elbowcal session report: {title}")
        rom = rom_stats(out["t"], out["flexion_deg"], out["pronation_deg"], out["state"])
        draw_report_table(bottom, rom, times, args.output_csv, args.recording_csv)
    else:
        fig = plt.figure(figsize=(12, 10.5), layout="constrained")
        draw(fig, out, rec, times, title)
    try:
        f = open(args.figure, "xb")  # "x": never overwrite, even if it appeared meanwhile
    except FileExistsError:
        print(f"elbow-plot: {args.figure} exists; not overwriting it", file=sys.stderr)
        return 1
    except OSError as e:
        print(f"elbow-plot: cannot write {args.figure}: {e.strerror}", file=sys.stderr)
        return 1
    try:
        with f:
            fig.savefig(f, format=ext[1:], dpi=100)
    except BaseException as e:
        os.unlink(args.figure)  # ours (created above): no half-written figure left behind
        if isinstance(e, OSError):
            print(f"elbow-plot: cannot write {args.figure}: {e.strerror or e}", file=sys.stderr)
            return 1
        raise
    print(args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
