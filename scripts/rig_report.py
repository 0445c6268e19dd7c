#!/usr/bin/env python3
"""Real-rig report (issue 12, item 6): replays every recording of a folder of real IMU recordings of
mechanical joints with optical/encoder truth (default ../shared/data/rig/) through elbow-replay and
prints markdown: one row per recording (zero pose, motion onset, convergence, share of moving time with
angles, RMSE per angle against the truth), the issue's targets per kind with pass/fail, and the hold
reasons and states that block each recording.

The truth is compared after three steps (docs/real-rigs.md):
  - lag: truth(t) is read at t - lag_ms (IMU time; the IMUs lead the optical reference, lag_ms < 0),
    lag_ms = the folder's summary.json "lag_ms"[--lag-key], else the .ref.json "sync"[--lag-key]
    "best_lag_ms", default key aligned_relative_vs_optical_relative;
  - re-zeroing: minus the mean truth over the tracker's zero-pose window (t_zero - --zero-window, t_zero],
    t_zero = elbow-replay --summary-json zero_pose_t_s;
  - sign: a rig has no anatomy, so each angle is compared with +truth and -truth; the better one counts.
Moving time: rows whose truth rate (central difference over --rate-span s) exceeds --rate-threshold deg/s
in either angle.

Python 3 standard library only.

  scripts/rig_report.py [FOLDER] [--build DIR] [--json FILE] [--check BASELINE.json]
                        [--write-baseline FILE] [--skip-if-absent]
Exit codes: 0 ok, 1 a regression against --check, 2 usage or input error, 77 --skip-if-absent and no data.
"""

import argparse
import bisect
import collections
import csv
import json
import math
import os
import re
import sys
import tempfile

from replay_run import REPO, f, num, replay_exe, run_replay

DEFAULT_FOLDER = os.path.normpath(os.path.join(REPO, "..", "shared", "data", "rig"))
SKIP = 77
LAG_KEYS = ("aligned_relative_vs_optical_relative", "imu1_vs_optical_prox", "imu2_vs_optical_dist",
            "raw_gyro_difference_vs_optical_relative")

# The issue's targets per kind: angles present [% of moving time], converged after onset [s] (None: no
# target), flexion and pronation RMSE [deg] (pronation None: "not reported", the tracker must leave it empty).
TARGETS = {
    "RING rigid s3s5": {"present_pct": 85.0, "converged_s": 10.0, "flexion_deg": 2.0, "pronation_deg": 3.0},
    "RING rigid s2s4": {"present_pct": 80.0, "converged_s": None, "flexion_deg": 3.5, "pronation_deg": 4.5},
    "RING nonrigid s3s5": {"present_pct": 50.0, "converged_s": None, "flexion_deg": 5.0, "pronation_deg": 7.0},
    "OpenAXES hinge": {"present_pct": 80.0, "converged_s": None, "flexion_deg": 2.0, "pronation_deg": None},
}


def kind_of(name):
    m = re.match(r"ring_t\d+_(rigid|nonrigid)_(s\d+s\d+)_", name)
    if m:
        return f"RING {m.group(1)} {m.group(2)}"
    if name.startswith("openaxes_"):
        return "OpenAXES hinge"
    return "other"


def read_truth(path):
    """(t, flexion_true_deg, pronation_true_deg) lists from a recording CSV (# comment lines skipped)."""
    with open(path, newline="") as fh:
        reader = csv.DictReader(line for line in fh if not line.startswith("#"))
        t, fl, pr = [], [], []
        for r in reader:
            v = [num(r.get(k)) for k in ("t", "flexion_true_deg", "pronation_true_deg")]
            if None not in v:
                t.append(v[0])
                fl.append(v[1])
                pr.append(v[2])
    if len(t) < 2:
        sys.exit(f"rig_report: {path}: no flexion_true_deg/pronation_true_deg truth")
    return t, fl, pr


def interp(ts, ys, x):
    """Linear interpolation, held at the ends."""
    i = bisect.bisect_right(ts, x)
    if i <= 0:
        return ys[0]
    if i >= len(ts):
        return ys[-1]
    a = (x - ts[i - 1]) / (ts[i] - ts[i - 1])
    return ys[i - 1] + a * (ys[i] - ys[i - 1])


def lag_of(folder, name, key, summary_list):
    """(lag_ms, source): summary.json lag_ms[key], else the .ref.json sync[key].best_lag_ms, else 0."""
    for e in summary_list:
        if e.get("file") == name and isinstance((e.get("lag_ms") or {}).get(key), (int, float)):
            return float(e["lag_ms"][key]), "summary.json"
    ref = os.path.join(folder, name[:-len(".csv")] + ".ref.json")
    if os.path.exists(ref):
        with open(ref) as fh:
            lag = ((json.load(fh).get("sync") or {}).get(key) or {}).get("best_lag_ms")
        if isinstance(lag, (int, float)):
            return float(lag), ".ref.json"
    return 0.0, "none (0)"


def truth_gaps_of(rec):
    """The spans [s] in which the truth is interpolated, not measured (the .ref.json's
    optical_gaps.spans_s: RING's optical gaps, slerped across); [] without them."""
    ref = rec[:-len(".csv")] + ".ref.json"
    if not os.path.exists(ref):
        return []
    with open(ref) as fh:
        spans = ((json.load(fh).get("optical_gaps") or {}).get("spans_s")) or []
    return [(float(a), float(b)) for a, b in spans]


def rmse(errors):
    return math.sqrt(sum(e * e for e in errors) / len(errors)) if errors else None


def signed_fit(est, truth):
    """RMSE of est against +truth and -truth: (better RMSE, its sign +1/-1). (None, None) without rows."""
    if not est:
        return None, None
    plus = rmse([e - t for e, t in zip(est, truth)])
    minus = rmse([e + t for e, t in zip(est, truth)])
    return (plus, 1) if plus <= minus else (minus, -1)


def analyse(rec, summ, rows, lag_ms, args):
    """Figures of one replayed recording (a JSON-able dict)."""
    tt, tf, tp = read_truth(rec)
    dof = 1 if all(abs(x) < 1e-9 for x in tp) else 2
    lag_s = lag_ms / 1000.0
    gaps = truth_gaps_of(rec)
    rows = [r for r in rows if num(r.get("t")) is not None]
    t = [num(r["t"]) for r in rows]
    truth = [(interp(tt, tf, x - lag_s), interp(tt, tp, x - lag_s)) for x in t]
    h = args.rate_span / 2.0

    def moving(x):
        rates = [(interp(tt, ys, x + h - lag_s) - interp(tt, ys, x - h - lag_s)) / (2.0 * h) for ys in (tf, tp)]
        return max(abs(v) for v in rates) > args.rate_threshold

    flex = [num(r.get("flexion_deg")) for r in rows]
    pro = [num(r.get("pronation_deg")) for r in rows]
    present = [fl is not None and (dof == 1 or p is not None) for fl, p in zip(flex, pro)]
    mov = [moving(x) for x in t]
    dt = 1.0 / summ["sample_rate_hz"] if summ.get("sample_rate_hz") else 0.0
    n_mov = sum(mov)

    zt = summ.get("zero_pose_t_s")
    res = {
        "kind": kind_of(os.path.basename(rec)), "dof": dof, "lag_ms": lag_ms, "rows": len(rows),
        "zero_pose_t_s": zt, "motion_onset_t_s": summ.get("motion_onset_t_s"),
        "converged_after_onset_s": summ.get("converged_after_onset_s"),
        "moving_s": n_mov * dt,
        "present_share": (sum(1 for m, p in zip(mov, present) if m and p) / n_mov) if n_mov else None,
        "rows_with_angles": sum(1 for x in flex if x is not None),
        "truth_zero_deg": None,
        "flexion_rmse_deg": None, "flexion_sign": None, "pronation_rmse_deg": None, "pronation_sign": None,
        "pronation_given_share": (sum(1 for p in pro if p is not None) / len(rows)) if rows else None,
        "q_rows": 0, "q_far_rows": 0, "q_far_share": None, "q_far_rows_in_truth_gaps": 0,
        "truth_gap_s": sum(b - a for a, b in gaps),
        "fit_converged": bool((summ.get("fit") or {}).get("converged")),
        "final_state": summ.get("final_state"),
        "hold_shares": {k: n / len(rows) for k, n in collections.Counter(r["hold"] for r in rows).most_common()},
        "state_shares": {k: n / len(rows) for k, n in collections.Counter(r["state"] for r in rows).most_common()},
    }
    if dof == 1:
        res["pronation_given_share"] = res["pronation_given_share"] or 0.0
    else:
        res["pronation_given_share"] = None  # pronation is reported on a 2-DoF rig: not a fault
    if zt is None:
        return res
    if args.zero_window > 0:
        win = [tr for x, tr in zip(t, truth) if zt - args.zero_window + 1e-9 < x <= zt + 1e-9]
    else:
        win = [min(zip(t, truth), key=lambda p: abs(p[0] - zt))[1]]
    z = [sum(w[k] for w in win) / len(win) for k in (0, 1)]
    res["truth_zero_deg"] = z
    ref = [(a - z[0], b - z[1]) for a, b in truth]
    fi = [i for i, x in enumerate(flex) if x is not None]
    res["flexion_rmse_deg"], res["flexion_sign"] = signed_fit([flex[i] for i in fi], [ref[i][0] for i in fi])
    if dof == 2:
        pi = [i for i, x in enumerate(pro) if x is not None]
        res["pronation_rmse_deg"], res["pronation_sign"] = signed_fit([pro[i] for i in pi], [ref[i][1] for i in pi])
    for i in fi:
        q = num(rows[i].get("quality"))
        if q is None or q < args.quality:
            continue
        err = abs(flex[i] - res["flexion_sign"] * ref[i][0])
        if dof == 2 and pro[i] is not None:
            err = max(err, abs(pro[i] - res["pronation_sign"] * ref[i][1]))
        # Where the truth is interpolated across an optical gap it is not a measurement: a far row
        # there is counted on its own, not as a fault (the RMSE still includes every row).
        in_gap = any(a <= t[i] - lag_s <= b for a, b in gaps)
        res["q_rows"] += 1
        if err > args.far_deg:
            if in_gap:
                res["q_far_rows_in_truth_gaps"] += 1
            else:
                res["q_far_rows"] += 1
    res["q_far_share"] = res["q_far_rows"] / res["q_rows"] if res["q_rows"] else None
    return res


def target_failures(r, far_deg):
    """The issue's target for this recording's kind: list of failed figures ([] = pass), None = no target."""
    tg = TARGETS.get(r["kind"])
    if tg is None:
        return None
    fails = []
    ps = r["present_share"]
    if ps is None or 100.0 * ps < tg["present_pct"]:
        fails.append(f"angles present {f(None if ps is None else 100 * ps, '.0f')}% < {tg['present_pct']:g}%")
    c = r["converged_after_onset_s"]
    if tg["converged_s"] is not None and (c is None or c > tg["converged_s"]):
        fails.append(f"converged after onset {f(c, '.1f')} s > {tg['converged_s']:g} s")
    if r["flexion_rmse_deg"] is None or r["flexion_rmse_deg"] > tg["flexion_deg"]:
        fails.append(f"flexion RMSE {f(r['flexion_rmse_deg'], '.2f')}° > {tg['flexion_deg']:g}°")
    if tg["pronation_deg"] is None:
        if r["pronation_given_share"]:
            fails.append(f"pronation given in {100 * r['pronation_given_share']:.0f}% of rows (not reported)")
    elif r["pronation_rmse_deg"] is None or r["pronation_rmse_deg"] > tg["pronation_deg"]:
        fails.append(f"pronation RMSE {f(r['pronation_rmse_deg'], '.2f')}° > {tg['pronation_deg']:g}°")
    if r["q_far_rows"]:
        fails.append(f"{r['q_far_rows']} rows with quality ≥ 0.5 beyond {far_deg:g}°")
    return fails


def sign_str(s):
    return "" if s is None else (" (+)" if s > 0 else " (−)")


def pct(x, spec=".0f"):
    return "–" if x is None else format(100.0 * x, spec) + "%"


def blockers(r):
    """One line: why this recording gives no (or few) angles, from the states, holds and the fit."""
    st, hs = r["state_shares"], r["hold_shares"]
    out = []
    if r["zero_pose_t_s"] is None:
        out.append("no zero pose (no still hold window in the whole recording): state zeroing throughout")
    elif r["motion_onset_t_s"] is None:
        out.append(f"zero pose only at t = {r['zero_pose_t_s']:.1f} s, after all motion (no onset)")
    if r["zero_pose_t_s"] is not None and not st.get("tracking"):
        out.append("estimator " + ("converged, but never tracking" if r["fit_converged"] else "not converged"))
    holds = [(v, k) for k, v in hs.items() if k != "none" and v >= 0.01]
    if holds:
        out.append("holds " + ", ".join(f"{k} {100 * v:.0f}%" for v, k in sorted(holds, reverse=True)))
    if r["q_far_rows"]:
        out.append(f"{r['q_far_rows']} confident rows beyond the limit")
    return "; ".join(out) if out else "nothing (tracking)"


def print_report(results, params, folder):
    p = print
    p(f"# Real-rig report: `{folder}`\n")
    p(f"Truth: read at t − lag (t: IMU time; lag: `{params['lag_key']}`, negative: the IMUs lead), minus its mean over the zero-pose "
      f"window of {params['zero_window_s']:g} s ending at the zero-pose time, compared up to sign per angle "
      f"((+)/(−): the better sign). Moving: truth rate over a {params['rate_span_s']:g} s central difference "
      f"above {params['rate_threshold_deg_s']:g}°/s in either angle. RMSE over every row with that angle. "
      f"Confident rows: quality ≥ {params['quality']:g}; far: more than {params['far_deg']:g}° from the truth "
      f"(rows whose truth time lies in an optical gap of the `.ref.json`, where the truth is interpolated, "
      f"are shown apart as \"in truth gaps\" and are not faults).\n")
    p("| recording | dof | lag [ms] | zero pose [s] | onset [s] | converged after onset [s] | moving [s] "
      "| angles in moving time | flexion RMSE [°] | pronation RMSE [°] | confident rows far | target |")
    p("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|")
    for name, r in results.items():
        if r["dof"] == 1:
            pro = "not reported" if not r["pronation_given_share"] else f"given in {pct(r['pronation_given_share'])} of rows"
        else:
            pro = f(r["pronation_rmse_deg"], ".2f") + sign_str(r["pronation_sign"])
        far = f"{r['q_far_rows']} of {r['q_rows']}" if r["q_rows"] else "– (none)"
        if r.get("q_far_rows_in_truth_gaps"):
            far += f" (+{r['q_far_rows_in_truth_gaps']} in truth gaps)"
        fails = r["target_failures"]
        tgt = "no target" if fails is None else ("**pass**" if not fails else "fail")
        p(f"| {name[:-4]} | {r['dof']} | {r['lag_ms']:g} | {f(r['zero_pose_t_s'], '.2f')} "
          f"| {f(r['motion_onset_t_s'], '.2f')} | {f(r['converged_after_onset_s'], '.2f')} | {r['moving_s']:.1f} "
          f"| {pct(r['present_share'], '.1f')} | {f(r['flexion_rmse_deg'], '.2f')}{sign_str(r['flexion_sign'])} "
          f"| {pro} | {far} | {tgt} |")
    p("\n## Targets per kind (issue 12)\n")
    p("Worst recording of each kind; a kind passes when every recording of it passes.\n")
    p("| kind | recordings | angles present | converged after onset | flexion RMSE | pronation RMSE | result |")
    p("|---|---:|---|---|---|---|---|")
    for kind, tg in TARGETS.items():
        rs = [r for r in results.values() if r["kind"] == kind]
        if not rs:
            p(f"| {kind} | 0 | ≥ {tg['present_pct']:g}% | | ≤ {tg['flexion_deg']:g}° | | no recording |")
            continue

        def worst(key, low_is_bad=False):
            v = [r[key] for r in rs]
            if None in v:
                return None
            return min(v) if low_is_bad else max(v)
        ps = worst("present_share", True)
        conv = "" if tg["converged_s"] is None else \
            f"≤ {tg['converged_s']:g} s: {f(worst('converged_after_onset_s'), '.1f')} s"
        if tg["pronation_deg"] is None:
            given = max(r["pronation_given_share"] or 0.0 for r in rs)
            pro = "not reported: " + ("none given" if not given else f"given in {pct(given)} of rows")
        else:
            pro = f"≤ {tg['pronation_deg']:g}°: {f(worst('pronation_rmse_deg'), '.2f')}°"
        ok = all(r["target_failures"] == [] for r in rs)
        p(f"| {kind} | {len(rs)} | ≥ {tg['present_pct']:g}%: {pct(ps)} | {conv} "
          f"| ≤ {tg['flexion_deg']:g}°: {f(worst('flexion_rmse_deg'), '.2f')}° | {pro} | "
          f"{'**pass**' if ok else 'fail'} |")
    p("\n## What blocks each recording\n")
    p("Shares of output rows per state and per hold reason (the estimator's `hold` column; `none` = a step "
      "was taken), and whether the estimator itself converged (summary `fit.converged`).\n")
    holds = sorted({k for r in results.values() for k in r["hold_shares"]},
                   key=lambda k: -sum(r["hold_shares"].get(k, 0.0) for r in results.values()))
    states = ["zeroing", "calibrating", "tracking"]
    p("| recording | " + " | ".join(states) + " | fit converged | " + " | ".join(holds) + " |")
    p("|---|" + "---:|" * len(states) + "---|" + "---:|" * len(holds))
    for name, r in results.items():
        p(f"| {name[:-4]} | " + " | ".join(pct(r["state_shares"].get(s, 0.0)) for s in states)
          + f" | {'yes' if r['fit_converged'] else 'no'} | "
          + " | ".join(pct(r["hold_shares"].get(k, 0.0)) for k in holds) + " |")
    p()
    for name, r in results.items():
        fails = r["target_failures"]
        p(f"- `{name[:-4]}`: {blockers(r)}." + (f" Target misses: {'; '.join(fails)}." if fails else ""))


def check(results, baseline, tol):
    """Regressions against a baseline (a --json/--write-baseline file): list of messages, [] = none."""
    bad = []
    for name, b in baseline["files"].items():
        r = results.get(name)
        if r is None:
            bad.append(f"{name}: in the baseline, but not replayed now (recording missing)")
            continue
        if b["rows_with_angles"] > 0 and r["rows_with_angles"] == 0:
            bad.append(f"{name}: gave angles ({b['rows_with_angles']} rows) in the baseline, now none")
        if b["present_share"] is not None and \
                100.0 * ((r["present_share"] or 0.0) - b["present_share"]) < -tol["present_points"]:
            bad.append(f"{name}: angles in moving time {pct(b['present_share'], '.1f')} -> "
                       f"{pct(r['present_share'], '.1f')} (down more than {tol['present_points']:g} points)")
        for key, label in (("flexion_rmse_deg", "flexion RMSE"), ("pronation_rmse_deg", "pronation RMSE")):
            if b[key] is not None and r[key] is not None and r[key] - b[key] > tol["rmse_deg"]:
                bad.append(f"{name}: {label} {b[key]:.2f} -> {r[key]:.2f}° (up more than {tol['rmse_deg']:g}°)")
        bc, rc = b["converged_after_onset_s"], r["converged_after_onset_s"]
        if bc is not None and (rc is None or rc - bc > tol["converged_s"]):
            bad.append(f"{name}: converged after onset {bc:.2f} s -> {f(rc, '.2f')} s "
                       f"(later by more than {tol['converged_s']:g} s)")
    for name, r in results.items():
        if r["q_far_rows"]:
            bad.append(f"{name}: {r['q_far_rows']} rows with quality ≥ {baseline['params']['quality']:g} "
                       f"beyond {baseline['params']['far_deg']:g}° from the truth (must be 0)")
    return bad


def with_gyro_bias(rec, index, bias_dps, out_dir):
    """A copy of the recording with a constant bias added to gyr1_* and gyr2_* (rad/s columns):
    0.8-1.2 times bias_dps per axis, alternating signs, fixed by the file's index and the axis."""
    path = os.path.join(out_dir, f"biased_{index:03d}.csv")
    with open(rec, encoding="utf-8") as src, open(path, "x", encoding="utf-8") as dst:
        header = None
        for line_no, line in enumerate(src, start=1):
            if line.startswith("#") or header is None:
                if not line.startswith("#"):
                    header = line.rstrip("\n").split(",")
                    cols = [(header.index(f"gyr{imu}_{a}"), 3 * (imu - 1) + k)
                            for imu in (1, 2) for k, a in enumerate("xyz") if f"gyr{imu}_{a}" in header]
                dst.write(line)
                continue
            cells = line.rstrip("\n").split(",")
            for col, k in cols:
                if col < len(cells) and cells[col] != "":
                    sign = 1.0 if (index + k) % 2 == 0 else -1.0
                    scale = 0.8 + 0.1 * ((index * 3 + k) % 5)
                    try:
                        cells[col] = repr(float(cells[col]) + sign * scale * math.radians(bias_dps))
                    except ValueError:
                        pass  # left as it is: elbow-replay names the cell
            dst.write(",".join(cells) + "\n")
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("folder", nargs="?", default=DEFAULT_FOLDER, help="default ../shared/data/rig")
    ap.add_argument("--build", default=os.path.join(REPO, "build", "host-release"),
                    help="build directory holding tools/elbow-replay (default build/host-release)")
    ap.add_argument("--replay-arg", action="append", default=[],
                    help="extra elbow-replay argument for every recording (repeatable), e.g. --replay-arg=--heading=6d")
    ap.add_argument("--zero-window", type=float, default=0.5,
                    help="length of the tracker's zero-pose averaging window [s] (ZeroPoseParams::hold_time_s), default 1")
    ap.add_argument("--lag-key", default=LAG_KEYS[0], choices=LAG_KEYS, help=f"which lag, default {LAG_KEYS[0]}")
    ap.add_argument("--rate-threshold", type=float, default=5.0, help="moving: truth rate above [deg/s], default 5")
    ap.add_argument("--rate-span", type=float, default=0.2, help="truth rate central difference span [s], default 0.2")
    ap.add_argument("--quality", type=float, default=0.5, help="confident rows: quality at least, default 0.5")
    ap.add_argument("--far-deg", type=float, default=15.0, help="confident rows must be within [deg], default 15")
    ap.add_argument("--json", help="write the results to this (new) file")
    ap.add_argument("--write-baseline", help="write the results as a baseline to this (new) file")
    ap.add_argument("--check", help="compare with this baseline; exit 1 on a regression")
    ap.add_argument("--tol-present", type=float, default=5.0, help="--check: angles-present share down [points], default 5")
    ap.add_argument("--tol-rmse", type=float, default=0.3, help="--check: RMSE up [deg], default 0.3")
    ap.add_argument("--tol-converged", type=float, default=1.0, help="--check: convergence later [s], default 1")
    ap.add_argument("--gyro-bias-dps", type=float, default=0.0,
                    help="replay copies with a constant gyro bias of about this much per axis [deg/s] "
                         "(0.8-1.2 times it, signs alternating, fixed per file and axis); default 0: as recorded")
    ap.add_argument("--fail-on-far", action="store_true",
                    help="exit 1 when any recording has a confident row beyond --far-deg outside the truth gaps")
    ap.add_argument("--skip-if-absent", action="store_true",
                    help=f"exit {SKIP} (CTest skip) when the folder is absent or holds no recording")
    args = ap.parse_args()

    names = sorted(n for n in os.listdir(args.folder) if n.endswith(".csv")) if os.path.isdir(args.folder) else []
    if not names:
        msg = f"rig_report: no recordings (*.csv) in {args.folder}"
        if args.skip_if_absent:
            print(msg + ": skipped")
            return SKIP
        print(msg, file=sys.stderr)
        return 2
    exe = replay_exe(args.build, "rig_report")
    summary_path = os.path.join(args.folder, "summary.json")
    summary_list = []
    if os.path.exists(summary_path):
        with open(summary_path) as fh:
            summary_list = json.load(fh)
    params = {"zero_window_s": args.zero_window, "lag_key": args.lag_key, "rate_threshold_deg_s": args.rate_threshold,
              "rate_span_s": args.rate_span, "quality": args.quality, "far_deg": args.far_deg,
              "replay_args": args.replay_arg, "gyro_bias_dps": args.gyro_bias_dps}
    results = {}
    with tempfile.TemporaryDirectory(prefix="rig_report.") as out_dir:
        for i, name in enumerate(names):
            rec = os.path.join(args.folder, name)
            replayed = with_gyro_bias(rec, i, args.gyro_bias_dps, out_dir) if args.gyro_bias_dps else rec
            _, _, summ, rows = run_replay(exe, replayed, out_dir, args.replay_arg, "rig_report", stem=f"{i:03d}")
            lag_ms, lag_src = lag_of(args.folder, name, args.lag_key, summary_list)
            r = analyse(rec, summ, rows, lag_ms, args)
            r["lag_source"] = lag_src
            r["target_failures"] = target_failures(r, args.far_deg)
            results[name] = r
    print_report(results, params, args.folder)
    doc = {"params": params, "files": results}
    for path in (args.json, args.write_baseline):
        if path:
            try:
                with open(path, "x", encoding="utf-8") as fh:
                    json.dump(doc, fh, indent=1, sort_keys=True, ensure_ascii=False)
                    fh.write("\n")
            except FileExistsError:
                print(f"rig_report: {path} exists (never overwritten); remove it first", file=sys.stderr)
                return 2
    far = [f"{n}: {r['q_far_rows']} confident rows beyond {args.far_deg:g}°" for n, r in results.items() if r["q_far_rows"]]
    if args.fail_on_far and far:
        for m in far:
            print(f"rig_report: FAR {m}", file=sys.stderr)
        return 1
    if args.check:
        with open(args.check, encoding="utf-8") as fh:
            baseline = json.load(fh)
        for k in ("zero_window_s", "lag_key", "rate_threshold_deg_s", "rate_span_s", "quality", "far_deg"):
            if baseline["params"].get(k) != params[k]:
                print(f"rig_report: warning: {k} is {params[k]} here, {baseline['params'].get(k)} in {args.check}")
        tol = {"present_points": args.tol_present, "rmse_deg": args.tol_rmse, "converged_s": args.tol_converged}
        bad = check(results, baseline, tol)
        new = [n for n in results if n not in baseline["files"]]
        print(f"\n## Check against `{os.path.relpath(os.path.abspath(args.check), REPO)}`\n")
        if new:
            print("Not in the baseline (not checked): " + ", ".join(new) + ".\n")
        for m in bad:
            print(f"- REGRESSION {m}")
            print(f"rig_report: REGRESSION {m}", file=sys.stderr)
        if bad:
            return 1
        print(f"No regression ({len(baseline['files'])} recordings).")
    return 0


if __name__ == "__main__":
    sys.exit(main())
