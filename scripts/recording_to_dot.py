#!/usr/bin/env python3
"""Writes a recording (docs/recording-format.md) as a pair of Movella DOT SDK exports, the layout that
elbow-convert reads (docs/convert.md): Rate quantities (with mag), Acc in m/s^2, Gyr in deg/s, values
rounded to float32, SampleTimeFine = START + t in microseconds, modulo 2^32 (so it can wrap).
For measurements and demonstrations of elbow-convert; Debian's python3 only.

  python3 scripts/recording_to_dot.py RECORDING.csv UPPER.csv FORE.csv [--start-us N]

Never overwrites UPPER.csv or FORE.csv.
"""
import argparse
import math
import os
import struct
import sys


def f32(x):
    return repr(struct.unpack("f", struct.pack("f", x))[0])


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("recording")
    ap.add_argument("upper")
    ap.add_argument("fore")
    ap.add_argument("--start-us", type=int, default=0, help="SampleTimeFine at t = 0 (default 0)")
    a = ap.parse_args()
    for p in (a.upper, a.fore):
        if os.path.exists(p):
            sys.exit("recording_to_dot.py: %s exists; never overwritten" % p)
    with open(a.recording) as f:
        lines = [l.rstrip("\n") for l in f if l.strip() and not l.startswith("#")]
    names = lines[0].split(",")
    col = {n.strip(): i for i, n in enumerate(names)}
    mag = all("mag%d_%s" % (k, c) in col for k in (1, 2) for c in "xyz")
    pad = "," * 17
    outs = []
    for k, path in ((1, a.upper), (2, a.fore)):
        f = open(path, "x")
        f.write("sep=,\n")
        for key, value in (("DeviceTag", str(k)), ("FirmwareVersion", "2.6.0"), ("AppVersion", "2023.6.0"),
                           ("SyncStatus", "Synced"), ("OutputRate", "100Hz"), ("FilterProfile", "General"),
                           ("Measurement Mode", "Rate quantities (with mag)" if mag else "Rate quantities"),
                           ("StartTime", "2023-07-11 20:06:00.086 +0200")):
            f.write("%s:,%s%s\n" % (key, value, pad))
        f.write("Movella Technologies B. V. 2005-2023,,%s\n\n" % pad)
        f.write("PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z" +
                (",Mag_X,Mag_Y,Mag_Z" if mag else "") + "\n")
        outs.append((k, f))
    for n, line in enumerate(lines[1:]):
        v = line.split(",")
        us = (a.start_us + round(float(v[col["t"]]) * 1e6)) % 2**32
        for k, f in outs:
            acc = [f32(float(v[col["acc%d_%s" % (k, c)]])) for c in "xyz"]
            gyr = [f32(math.degrees(float(v[col["gyr%d_%s" % (k, c)]]))) for c in "xyz"]
            m = [f32(float(v[col["mag%d_%s" % (k, c)]])) for c in "xyz"] if mag else []
            f.write(", ".join([str(n + 1), str(us)] + acc + gyr + m) + "\n")
    for _, f in outs:
        f.close()


if __name__ == "__main__":
    main()
