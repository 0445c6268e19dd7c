"""Shared helpers of the report scripts (real_report.py, rig_report.py): find and run elbow-replay,
read its output. Python 3 standard library only."""

import csv
import json
import math
import os
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def replay_exe(build, prog):
    """Path of tools/elbow-replay in the build folder; exits with a hint when it is not built."""
    exe = os.path.join(build, "tools", "elbow-replay")
    if not os.path.exists(exe):
        sys.exit(f"{prog}: {exe} not found; build it: cmake --build --preset host-release --target elbow-replay")
    return exe


def run_replay(exe, recording, out_dir, extra_args=(), prog="replay_run", stem="replay"):
    """Runs elbow-replay on recording into out_dir/STEM.csv and out_dir/STEM.json (--summary-json).
    Returns (command, stderr, summary dict, output rows as dicts). elbow-replay never overwrites:
    an existing output is an error."""
    out_csv = os.path.join(out_dir, stem + ".csv")
    summary = os.path.join(out_dir, stem + ".json")
    for p in (out_csv, summary):
        if os.path.exists(p):
            sys.exit(f"{prog}: {p} exists (elbow-replay never overwrites); choose another output folder")
    cmd = [exe, recording, "-o", out_csv, "--summary-json", summary] + list(extra_args)
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"{prog}: {' '.join(cmd)} failed ({proc.returncode}):\n{proc.stderr}")
    with open(summary) as f:
        summ = json.load(f)
    with open(out_csv, newline="") as f:
        rows = list(csv.DictReader(f))
    return cmd, proc.stderr, summ, rows


def num(s):
    """float(s) if finite, else None (empty CSV fields, NaN, junk)."""
    try:
        v = float(s)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def f(v, spec=".3f"):
    """Formats a number, '–' for None."""
    return "–" if v is None else format(v, spec)
