#!/usr/bin/env python3
"""How reliable elbow-replay's input checks are (docs/replay.md, "Input checks"): each recording is
replayed as it is and in mistaken variants (IMUs swapped, gyro in deg/s, accelerometer in g, one
accelerometer axis negated, t in ms, a 5 s gap), and the verdicts are tabulated.

usage: scripts/input_checks_reliability.py [--replay BIN] [--sim BIN] [--seeds N] [FILE.csv ...]
Without files it simulates N seeds (default 20, from --first-seed, default 1) with elbow-sim (40 s,
default parameters plus --sim-args).
"""
import argparse, csv, io, json, os, subprocess, sys, tempfile

IMU_COLS = ["gyr%d_x", "gyr%d_y", "gyr%d_z", "acc%d_x", "acc%d_y", "acc%d_z", "mag%d_x", "mag%d_y", "mag%d_z"]


def read(path):
    comments, rows = [], []
    with open(path, newline="") as f:
        lines = f.read().splitlines()
    body = [l for l in lines if l.strip() and not l.lstrip().startswith("#")]
    comments = [l for l in lines if l.lstrip().startswith("#")]
    reader = csv.reader(body)
    header = [h.strip() for h in next(reader)]
    rows = [r for r in reader]
    return comments, header, rows


def write(path, comments, header, rows):
    with open(path, "w", newline="") as f:
        for c in comments:
            f.write(c + "\n")
        w = csv.writer(f, lineterminator="\n")
        w.writerow(header)
        w.writerows(rows)


def variant(kind, comments, header, rows):
    """A mistaken copy of (header, rows); comments dropped for the swap (the raw-log settings)."""
    h = list(header)
    col = {n: i for i, n in enumerate(h)}
    out = [list(r) for r in rows]
    truth = [i for i, n in enumerate(h) if "_true" in n]
    if kind == "swapped":
        for name in IMU_COLS:
            a, b = name % 1, name % 2
            if a in col and b in col:
                h[col[a]], h[col[b]] = b, a
        keep = [i for i in range(len(h)) if i not in truth]
        return [], [h[i] for i in keep], [[r[i] for i in keep] for r in out]
    def scale(names, k):
        for r in out:
            for n in names:
                r[col[n]] = repr(float(r[col[n]]) * k)
    if kind == "gyro_deg_s":
        scale([n % i for n in IMU_COLS[:3] for i in (1, 2)], 57.29577951308232)
    elif kind == "acc_g":
        scale([n % i for n in IMU_COLS[3:6] for i in (1, 2)], 1 / 9.80665)
    elif kind.startswith("flip_"):
        scale([kind[5:]], -1.0)  # flip_acc1_y
    elif kind == "time_ms":
        scale(["t"], 1000.0)
    elif kind == "gap_5s":
        t0 = float(out[0][col["t"]])
        for r in out:
            t = float(r[col["t"]])
            if t - t0 >= 20.0:
                r[col["t"]] = repr(t + 5.0)
    return comments, h, out


def replay(binary, path, tmp):
    summary = os.path.join(tmp, "s.json")
    if os.path.exists(summary):
        os.remove(summary)
    p = subprocess.run([binary, path, "--quiet", "--summary-json", summary], stdout=subprocess.DEVNULL,
                       stderr=subprocess.PIPE,
                       text=True)
    if p.returncode != 0:
        return {"exit": p.returncode, "error": p.stderr.strip().splitlines()[-1] if p.stderr else ""}
    with open(summary) as f:
        j = json.load(f)
    return {"exit": 0, "warnings": [w["check"] for w in j["warnings"]],
            "order": j["input_checks"]["imu_order"], "agreement": j["input_checks"]["gravity_agreement"]}


def verdict(kind, r):
    """(detected, false alarm) for one run of one variant."""
    w = r.get("warnings", [])
    err = r.get("error", "")
    if kind == "as_is":
        return (r["exit"] == 0 and not w), (r["exit"] != 0 or bool(w))
    if kind == "swapped":
        return "imu_order" in w, False
    if kind == "gyro_deg_s":
        return r["exit"] != 0 and "deg/s" in err, False
    if kind == "acc_g":
        return r["exit"] != 0 and "--acc-unit g" in err, False
    if kind.startswith("flip_"):
        return "acc_sign" in w, False
    if kind == "time_ms":
        return r["exit"] != 0 and "--time-unit ms" in err, False
    if kind == "gap_5s":
        return "gap" in w, False
    return False, False


KINDS = ["as_is", "swapped", "gyro_deg_s", "acc_g", "flip_acc1_y", "flip_acc1_z", "flip_acc2_x", "flip_acc2_y",
         "time_ms", "gap_5s"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--replay", default="build/host-release/tools/elbow-replay")
    ap.add_argument("--sim", default="build/host-release/tools/elbow-sim")
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--first-seed", type=int, default=1)
    ap.add_argument("--sim-args", default="", help="more elbow-sim options, e.g. '--side left --no-mag'")
    ap.add_argument("--verbose", action="store_true")
    ap.add_argument("files", nargs="*")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        files = a.files
        if not files:
            files = []
            for s in range(a.first_seed, a.first_seed + a.seeds):
                p = os.path.join(tmp, "sim%d.csv" % s)
                subprocess.run([a.sim, "-o", p, "--seed", str(s)] + a.sim_args.split(), check=True,
                               capture_output=True)
                files.append(p)
        tally = {k: [0, 0] for k in KINDS}
        scores = {"as_is": [], "swapped": []}
        for path in files:
            comments, header, rows = read(path)
            line = []
            for kind in KINDS:
                c, h, r = (comments, header, rows) if kind == "as_is" else variant(kind, comments, header, rows)
                vpath = os.path.join(tmp, "v.csv")
                if os.path.exists(vpath):
                    os.remove(vpath)
                write(vpath, c, h, r)
                res = replay(a.replay, vpath, tmp)
                ok, _ = verdict(kind, res)
                tally[kind][0] += ok
                tally[kind][1] += 1
                if kind in scores and res["exit"] == 0:
                    scores[kind].append(res["order"]["score"] if res["order"]["tested"] else None)
                line.append("%s=%s" % (kind, "ok" if ok else "MISS"))
                if a.verbose:
                    print(os.path.basename(path), kind, json.dumps(res), file=sys.stderr)
            print(os.path.basename(path) if a.files else "seed %s" % os.path.basename(path)[3:-4], " ".join(line))
        print()
        print("| variant | right verdict |")
        print("|---|---|")
        for k in KINDS:
            print("| %s | %d of %d |" % (k, tally[k][0], tally[k][1]))
        for k, v in scores.items():
            print("IMU-order scores, %s: %s" % (k, ", ".join("n/a" if s is None else "%.2f" % s for s in v)))


if __name__ == "__main__":
    main()
