#!/usr/bin/env python3
"""Report on a (real) recording replayed through elbow-replay (issue 6, "Real data").

Runs elbow-replay on the recording (default: the shared real arm recording, 6D), then prints a
markdown report to stdout:
  - a time table every --bin seconds: state, the most frequent hold reason in that bin, delta,
    heading rating, quality and the estimator's axes at the end of the bin;
  - the fraction of time per hold reason;
  - delta(t): range, net drift and drift rate;
  - the axis spread over the last --last seconds: mean axis direction and RMS / max angle from it,
    for both axes; called "converged" only over rows whose state is tracking, otherwise the spread
    of the unconverged estimate, said so;
  - what limits convergence: the estimator's residual ratio and axis std-devs against the
    convergence gates and the quality figure's zero points (elbow-replay --summary-json "fit").

Python 3 standard library only. Usage and interpretation: docs/real-data.md.

  scripts/real_report.py [RECORDING.csv] [--build DIR] [--heading 6d|9d|auto] [--keep DIR]
"""

import argparse
import collections
import math
import os
import sys
import tempfile

from replay_run import REPO, f, num, replay_exe, run_replay
DEFAULT_RECORDING = os.path.normpath(os.path.join(REPO, "..", "shared", "data", "arm", "qmt_right_arm.csv"))


def axes_of(r):
    a = [num(r.get(k)) for k in ("axis1_x", "axis1_y", "axis1_z")]
    b = [num(r.get(k)) for k in ("axis2_x", "axis2_y", "axis2_z")]
    return (a if None not in a else None), (b if None not in b else None)


def dot(u, v):
    return sum(x * y for x, y in zip(u, v))


def unit(v):
    n = math.sqrt(dot(v, v))
    return [x / n for x in v] if n > 0 else None


def angle_deg(u, v):
    """Angle between unit vectors, sign-blind (the cost cannot tell a from -a)."""
    c = min(1.0, abs(dot(u, v)))
    return math.degrees(math.acos(c))


def axis_spread(vectors):
    """Sign-aligned mean direction of unit vectors, RMS and max angle from it [deg]."""
    if not vectors:
        return None
    mean = vectors[-1]
    for _ in range(5):  # align signs to the current mean, re-average
        s = [0.0, 0.0, 0.0]
        for v in vectors:
            sg = 1.0 if dot(v, mean) >= 0 else -1.0
            s = [si + sg * vi for si, vi in zip(s, v)]
        m = unit(s)
        if m is None:
            break
        mean = m
    ang = [angle_deg(v, mean) for v in vectors]
    rms = math.sqrt(sum(x * x for x in ang) / len(ang))
    return mean, rms, max(ang), len(vectors)


def unwrap_deg(values):
    out = []
    for v in values:
        if out:
            d = v - out[-1]
            d -= 360.0 * round(d / 360.0)
            out.append(out[-1] + d)
        else:
            out.append(v)
    return out


def linfit_slope(ts, ys):
    n = len(ts)
    if n < 2:
        return None
    mt, my = sum(ts) / n, sum(ys) / n
    stt = sum((t - mt) ** 2 for t in ts)
    return sum((t - mt) * (y - my) for t, y in zip(ts, ys)) / stt if stt > 0 else None


def fmt_vec(v, digits=3):
    return "–" if v is None else "(" + ", ".join(f"{x:+.{digits}f}" for x in v) + ")"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("recording", nargs="?", default=DEFAULT_RECORDING)
    ap.add_argument("--build", default=os.path.join(REPO, "build", "host-release"),
                    help="build directory holding tools/elbow-replay (default build/host-release)")
    ap.add_argument("--heading", default="6d", choices=["6d", "9d", "auto"], help="default 6d")
    ap.add_argument("--bin", type=float, default=5.0, help="time table step [s], default 5")
    ap.add_argument("--last", type=float, default=50.0, help="axis spread over the last ... s, default 50")
    ap.add_argument("--keep", help="write replay.csv and summary.json into this (new) directory")
    args = ap.parse_args()

    exe = replay_exe(args.build, "real_report")
    extra = ["--heading", args.heading] if args.heading else []
    if args.keep:
        os.makedirs(args.keep, exist_ok=True)
        out_dir = args.keep
        cmd, stderr, summ, rows = run_replay(exe, args.recording, out_dir, extra, "real_report")
    else:
        with tempfile.TemporaryDirectory(prefix="real_report.") as out_dir:
            cmd, stderr, summ, rows = run_replay(exe, args.recording, out_dir, extra, "real_report")

    rows = [r for r in rows if num(r["t"]) is not None]
    if not rows:
        sys.exit("real_report: no rows with a finite t")
    t = [num(r["t"]) for r in rows]
    t0, t1 = t[0], t[-1]
    fit = summ.get("fit") or {}
    p = print

    p(f"# elbow-replay report: `{os.path.basename(args.recording)}`\n")
    p("Command: `" + " ".join(os.path.relpath(c, REPO) if os.path.isabs(c) and c.startswith(REPO) else c
                             for c in cmd[:2]) + f" --heading {args.heading} …`  ")
    p(f"{len(rows)} rows, t {t0:.2f} … {t1:.2f} s; final state **{summ.get('final_state')}**, "
      f"final quality {f(summ.get('final_quality'), '.4f')}; axes converged: "
      f"{'t = %.2f s' % summ['converged_t_s'] if summ.get('converged') else 'never'}; "
      f"zero pose {f(summ.get('zero_pose_t_s'), '.2f')} s; motion onset {f(summ.get('motion_onset_t_s'), '.2f')} s.\n")

    # ---- time table
    p(f"## Every {args.bin:g} s\n")
    p("State, δ, rating, quality and axes at the end of each bin; hold: the most frequent hold reason in the bin "
      "(share of its rows); tracking: share of rows in state tracking; quality: at the end (max in the bin).\n")
    p("| t [s] | state | tracking | hold (share) | δ [°] | rating | quality | flexion axis (IMU1) | pronation axis (IMU2) |")
    p("|---:|---|---:|---|---:|---:|---:|---|---|")
    edge = t0 + args.bin
    bin_rows = []
    for i, r in enumerate(rows):
        bin_rows.append(r)
        last = i == len(rows) - 1
        if last or t[i + 1] >= edge - 1e-9:
            holds = collections.Counter(x["hold"] for x in bin_rows)
            hold, hn = holds.most_common(1)[0]
            trk = sum(1 for x in bin_rows if x["state"] == "tracking") / len(bin_rows)
            a, b = axes_of(r)
            qmax = max((num(x.get("quality")) or 0.0) for x in bin_rows)
            p(f"| {num(r['t']):.1f} | {r['state']} | {trk:.0%} | {hold} ({hn / len(bin_rows):.0%}) | "
              f"{f(num(r.get('heading_offset_deg')), '.1f')} | {f(num(r.get('heading_rating')), '.2f')} | "
              f"{f(num(r.get('quality')), '.3f')} ({qmax:.3f}) | {fmt_vec(a)} | {fmt_vec(b)} |")
            bin_rows = []
            while not last and t[i + 1] >= edge - 1e-9:
                edge += args.bin
    p()

    # ---- hold reasons
    p("## Time per hold reason\n")
    holds = collections.Counter(r["hold"] for r in rows)
    p("| hold reason | rows | share |")
    p("|---|---:|---:|")
    for h, n in holds.most_common():
        p(f"| {h} | {n} | {n / len(rows):.1%} |")
    states = collections.Counter(r["state"] for r in rows)
    p("\nStates: " + ", ".join(f"{s} {n / len(rows):.1%}" for s, n in states.most_common()) + ".\n")

    # ---- delta(t)
    p("## Heading offset δ(t)\n")
    dl = [(num(r["t"]), num(r.get("heading_offset_deg")), num(r.get("heading_rating")) or 0.0)
          for r in rows if axes_of(r)[0] is not None and num(r.get("heading_offset_deg")) is not None]
    first_rated = next((i for i, x in enumerate(dl) if x[2] > 0), None)
    if first_rated is not None:
        n_est = len(dl)
        dl = dl[first_rated:]  # before the first observable window, delta is only its start value
        dt_, dv, dr = zip(*dl)
        jumps = sum(1 for x, y in zip(dv, dv[1:]) if abs((y - x + 180.0) % 360.0 - 180.0) > 20.0)
        du = unwrap_deg(dv)
        rated = sum(1 for x in dr if x > 0)
        p(f"From the first row with heading rating > 0 (t {dt_[0]:.1f} s; {n_est - len(dl)} earlier rows with "
          f"axes but δ not yet observed) to the end: δ "
          f"unwrapped min {min(du):.1f}°, max {max(du):.1f}° (range {max(du) - min(du):.1f}°), "
          f"first {du[0]:.1f}°, last {du[-1]:.1f}° (net {du[-1] - du[0]:+.1f}°); "
          f"{jumps} jumps of more than 20° between consecutive rows (restarts, the δ + π ambiguity).  ")
        lt = [(x, y) for x, y in zip(dt_, du) if x >= t1 - args.last]
        lj = sum(1 for (x, y), y2 in zip(zip(dt_, dv), dv[1:])
                 if x >= t1 - args.last and abs((y2 - y + 180.0) % 360.0 - 180.0) > 20.0)
        if len(lt) > 1:
            s = linfit_slope([x for x, _ in lt], [y for _, y in lt])
            lv = [y for _, y in lt]
            p(f"Last {args.last:g} s: unwrapped δ {min(lv):.1f} … {max(lv):.1f}° (range {max(lv) - min(lv):.1f}°), "
              f"least-squares trend {f(s * 60 if s is not None else None, '+.1f')}°/min"
              + (f" (this includes {lj} of the jumps, so it is not a filter drift)" if lj else "") + ".  ")
        lr = [v for x, v, rr in dl if x >= t1 - args.last and rr > 0]
        if lr:
            cm = math.degrees(math.atan2(sum(math.sin(math.radians(v)) for v in lr),
                                         sum(math.cos(math.radians(v)) for v in lr)))
            dev = [abs((v - cm + 180.0) % 360.0 - 180.0) for v in lr]
            p(f"Last {args.last:g} s, rows with rating > 0 only ({len(lr)}): circular mean δ {cm:.1f}°, "
              f"RMS deviation {math.sqrt(sum(d * d for d in dev) / len(dev)):.1f}°, max {max(dev):.1f}°.  ")
        p(f"Heading rating > 0 (δ observable and updating) in {rated / len(dl):.1%} of those rows; "
          f"mean rating {sum(dr) / len(dr):.2f}.\n")
    else:
        p("δ was never observable (no row with an axis estimate and heading rating > 0).\n")

    # ---- axis spread
    p(f"## Axis spread over the last {args.last:g} s\n")
    last_rows = [r for r in rows if num(r["t"]) >= t1 - args.last and axes_of(r)[0] is not None]
    trk_rows = [r for r in last_rows if r["state"] == "tracking"]
    if trk_rows:
        use, label = trk_rows, f"**converged** spread: the {len(trk_rows)} rows in state tracking"
    else:
        use = last_rows
        label = (f"**not converged**: no row of the last {args.last:g} s is in state tracking, so this is the "
                 f"spread of the unconverged estimate over its {len(last_rows)} rows, not a converged spread")
    p(label + ".\n")
    if use:
        p("| axis | mean direction | RMS angle from mean [°] | max [°] | rows |")
        p("|---|---|---:|---:|---:|")
        for name, k in (("flexion (IMU1)", 0), ("pronation (IMU2)", 1)):
            sp = axis_spread([axes_of(r)[k] for r in use])
            p(f"| {name} | {fmt_vec(sp[0])} | {sp[1]:.2f} | {sp[2]:.2f} | {sp[3]} |")
        p()

    # ---- what limits convergence
    p("## What limits convergence\n")
    if fit:
        rg, sg = fit.get("residual_ratio_gate"), fit.get("axis_std_gate_deg")
        # The gates are products of scaled parameters (0.49999999999995026): print them as set.
        rg = None if rg is None else float(f"{rg:.6g}")
        sg = None if sg is None else float(f"{sg:.6g}")
        sz, rz = fit.get("quality_axis_std_zero_deg"), fit.get("quality_residual_ratio_zero")
        te = fit.get("ticks_with_estimate") or 0
        p("| figure | final | mean over the run | convergence gate | quality term (final) |")
        p("|---|---:|---:|---:|---:|")
        rf, sf, spf = (fit.get("residual_ratio_final"), fit.get("flexion_axis_std_deg_final"),
                       fit.get("pronation_axis_std_deg_final"))
        rt = None if rf is None or not rz else max(0.0, 1 - rf / rz)
        st = None if sf is None or spf is None or not sz else max(0.0, 1 - max(sf, spf) / sz)
        p(f"| residual ratio RMS e / RMS ‖ω_r‖ | {f(rf)} | {f(fit.get('residual_ratio_mean'))} | < {rg} | {f(rt, '.2f')} |")
        p(f"| flexion axis std-dev [°] | {f(sf, '.2f')} | {f(fit.get('flexion_axis_std_deg_mean'), '.2f')} | < {sg} | "
          f"{f(st, '.2f')} (max of the two) |")
        p(f"| pronation axis std-dev [°] | {f(spf, '.2f')} | {f(fit.get('pronation_axis_std_deg_mean'), '.2f')} | < {sg} | |")
        re_ = fit.get("rms_residual_rad_s_final")
        if re_ is not None and rf:
            p(f"| RMS residual e / RMS ‖ω_r‖ in the final window [°/s] | {math.degrees(re_):.2f} / "
              f"{math.degrees(re_ / rf):.1f} | | | |")
        below = fit.get("ticks_residual_ratio_below_gate", 0)
        p(f"\nResidual ratio under its gate in {below / te:.1%} of the {te} ticks with an estimate. "
          f"Estimator: {'converged' if fit.get('converged') else 'not converged'}, {fit.get('steps_total')} steps, "
          f"{fit.get('restarts')} restarts of the multi-start search.  ")
        moving = [h for h in holds if h not in ("none",)]
        top = sorted(((holds[h], h) for h in moving), reverse=True)[:3]
        p("Most frequent holds (no step taken): " + ", ".join(f"{h} {n / len(rows):.1%}" for n, h in top) + ".  ")
        limits = []
        if sf is not None and spf is not None and max(sf, spf) >= sg:
            limits.append(f"the axis std-devs ({sf:.2f}°, {spf:.2f}°) are above the {sg}° gate: the motion does "
                          f"not determine the axes")
        if rf is not None and rf >= rg:
            limits.append(f"the residual ratio {rf:.3f} is above the {rg} gate: the motion fits a 2-DoF joint poorly")
        if not limits:
            limits.append("no gate is failed at the end of the run")
        p("Limiting at the end: " + "; ".join(limits) + ".\n")
    else:
        p("elbow-replay's summary has no `fit` object (an older build): rebuild elbow-replay.\n")


if __name__ == "__main__":
    main()
