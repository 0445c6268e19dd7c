#!/usr/bin/env python3
"""Measures the elbow-angle accuracy on the project's simulator over several seeds and scenarios.

For every scenario and seed it runs elbow-sim, then elbow-replay --summary-json, and prints one
markdown table per scenario (convergence time, axis errors, angle RMSE after 10 s of motion) plus the
mean and worst case. Used for docs/accuracy.md:

    python3 scripts/accuracy.py --build build/host-release --seeds 1-10
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

SCENARIOS = {
    # name: (description, elbow-sim options, elbow-replay options)
    "9d-40s": ("9D, 40 s, MTw-class noise, speed 1", ["--duration", "40"], []),
    "9d-slow": ("9D, 40 s, half speed", ["--duration", "40", "--speed", "0.5"], []),
    "9d-fast": ("9D, 40 s, double speed", ["--duration", "40", "--speed", "2"], []),
    "9d-left": ("9D, 40 s, left arm", ["--duration", "40", "--side", "left"], ["--side", "left"]),
    "9d-180s": ("9D, 180 s, bias up to 0.5 deg/s", ["--duration", "180"], []),
    "6d-40s": ("6D (no magnetometer), 40 s", ["--duration", "40", "--no-mag"], ["--heading", "6d"]),
    "6d-fast": ("6D (no magnetometer), 40 s, double speed", ["--duration", "40", "--speed", "2", "--no-mag"], ["--heading", "6d"]),
    "6d-slow": ("6D (no magnetometer), 40 s, half speed", ["--duration", "40", "--speed", "0.5", "--no-mag"], ["--heading", "6d"]),
    "9d-fast-magonly": ("9D, 40 s, double speed, replayed with --heading 9d", ["--duration", "40", "--speed", "2"], ["--heading", "9d"]),
    "6d-180s": ("6D (no magnetometer), 180 s", ["--duration", "180", "--no-mag"], ["--heading", "6d"]),
    "9d-disturbed": ("9D, 40 s, 40 deg field disturbance of 8 s at the forearm from 15 s",
                     ["--duration", "40", "--mag-disturbance", "fore:15:8:40"], []),
    "9d-startup-disturbed": ("9D, 40 s, 40 deg field disturbance of 10 s at the forearm from 0 s (during the zero pose)",
                             ["--duration", "40", "--mag-disturbance", "fore:0:10:40"], []),
    "9d-startup-disturbed-magonly": ("the same, replayed with --heading 9d",
                                     ["--duration", "40", "--mag-disturbance", "fore:0:10:40"], ["--heading", "9d"]),
    "9d-startup-disturbed-6d": ("the same, replayed with --heading 6d (magnetometers ignored)",
                                ["--duration", "40", "--mag-disturbance", "fore:0:10:40"], ["--heading", "6d"]),
    "9d-disturbed-magonly": ("the same, replayed with --heading 9d (magnetometers always trusted)",
                             ["--duration", "40", "--mag-disturbance", "fore:15:8:40"], ["--heading", "9d"]),
}


def parse_seeds(text):
    seeds = []
    for part in text.split(","):
        if "-" in part:
            lo, hi = part.split("-")
            seeds.extend(range(int(lo), int(hi) + 1))
        else:
            seeds.append(int(part))
    return seeds


def run_one(build, scenario, seed, workdir, extra_replay=()):
    _, sim_opts, replay_opts = SCENARIOS[scenario]
    replay_opts = replay_opts + list(extra_replay)
    rec = os.path.join(workdir, f"{scenario}-{seed}.csv")
    out = os.path.join(workdir, f"{scenario}-{seed}-out.csv")
    summary = os.path.join(workdir, f"{scenario}-{seed}.json")
    subprocess.run([os.path.join(build, "tools", "elbow-sim"), "-o", rec, "--seed", str(seed)] + sim_opts,
                   check=True, stderr=subprocess.DEVNULL)
    subprocess.run([os.path.join(build, "tools", "elbow-replay"), rec, "-o", out, "--quiet",
                    "--summary-json", summary] + replay_opts, check=True)
    with open(summary) as f:
        return json.load(f)


def fmt(x, digits=2):
    return "-" if x is None else f"{x:.{digits}f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--build", default="build/host-release", help="build folder with tools/")
    ap.add_argument("--seeds", default="1-10", help="e.g. 1-10 or 1,4,7")
    ap.add_argument("--scenarios", default=",".join(SCENARIOS), help="comma-separated names")
    ap.add_argument("--json", help="also write all summaries to this file")
    ap.add_argument("--replay-arg", action="append", default=[],
                    help="extra elbow-replay argument for every run (repeatable), e.g. --replay-arg=--startup-until-timeout")
    args = ap.parse_args()
    seeds = parse_seeds(args.seeds)
    everything = {}
    with tempfile.TemporaryDirectory(prefix="elbowcal-accuracy-") as workdir:
        for scenario in args.scenarios.split(","):
            if scenario not in SCENARIOS:
                print(f"accuracy.py: unknown scenario '{scenario}'", file=sys.stderr)
                return 2
            rows = []
            for seed in seeds:
                s = run_one(args.build, scenario, seed, workdir, args.replay_arg)
                rows.append((seed, s))
            everything[scenario] = {str(seed): s for seed, s in rows}
            print(f"\n### {scenario}: {SCENARIOS[scenario][0]}\n")
            print("| seed | converged after onset [s] | axes within 2° after onset [s] | final axis err flex / pro [°] "
                  "| flexion RMSE [°] | pronation RMSE [°] | max |err| flex / pro [°] |")
            print("|---|---|---|---|---|---|---|")
            flex, pro, conv, within = [], [], [], []
            for seed, s in rows:
                ta = s.get("truth_axes") or {}
                settled = (s.get("truth_angles") or {}).get("settled") or {}
                c = s.get("converged_after_onset_s")
                w = ta.get("within_after_onset_s")
                fr, pr = settled.get("flexion_rmse_deg"), settled.get("pronation_rmse_deg")
                conv.append(c)
                within.append(w)
                flex.append(fr)
                pro.append(pr)
                print(f"| {seed} | {fmt(c)} | {fmt(w) if ta.get('within') else 'never'} "
                      f"| {fmt(ta.get('flexion_axis_error_deg'))} / {fmt(ta.get('pronation_axis_error_deg'))} "
                      f"| {fmt(fr)} | {fmt(pr)} "
                      f"| {fmt(settled.get('flexion_max_abs_deg'), 1)} / {fmt(settled.get('pronation_max_abs_deg'), 1)} |")

            def stats(values):
                v = [x for x in values if x is not None]
                if len(v) != len(values) or not v:
                    return "-", "-"
                return fmt(sum(v) / len(v)), fmt(max(v))
            never = sum(1 for x in within if x is None)
            print(f"| **mean / worst** | {' / '.join(stats(conv))} | {' / '.join(stats(within))}"
                  f"{f' ({never} never)' if never else ''} | | {' / '.join(stats(flex))} | {' / '.join(stats(pro))} | |")
    if args.json:
        with open(args.json, "x") as f:
            json.dump(everything, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
