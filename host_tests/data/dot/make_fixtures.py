#!/usr/bin/env python3
"""Writes the Movella DOT test exports in this folder (docs/convert.md, "Test files").

The layout follows the Movella DOT SDK's CSV logger (XsensDotLogger): a "sep=," line, key/value lines
padded with 17 commas, the copyright line, a blank line, the column row, then rows with ", " between
the values; numbers as Java prints a double (E notation below 1e-3), sensor values rounded to float32
as the sensor sends them. The app's recording export has no SyncStatus/OutputRate/FilterProfile and no
Measurement Mode line, and a trailing comma on the column row and on every row.

The motion is simple and self-consistent: at rest for 1 s, then each sensor turns about one axis
(upper arm about x, forearm about y) at up to 60 deg/s, the accelerometer following gravity
(dg/dt = -w x g). SampleTimeFine starts 2.5 s before its 32-bit wrap, so every file wraps.
Run from this folder: python3 make_fixtures.py
"""
import math
import struct

RATE_HZ = 60
PERIOD_US = 1_000_000 // RATE_HZ  # 16666 us, as the sensor's clock steps (16666 or 16667)
G = 9.80665
START_US = 2**32 - 2_500_000
PAD = "," * 17


def f32(x):
    return struct.unpack("f", struct.pack("f", x))[0]


def java(x):
    """Java's Double.toString of a float32 widened to double."""
    x = f32(x)
    if x == 0:
        return "0.0"
    if 1e-3 <= abs(x) < 1e7:
        s = repr(x)
        return s if "." in s else s + ".0"
    m, e = ("%.16e" % x).split("e")
    s = repr(x)
    digits = s.replace("-", "").replace(".", "").split("e")[0].lstrip("0")
    mant = (("-" if x < 0 else "") + digits[0] + "." + (digits[1:] or "0"))
    return mant + "E" + str(int(e))


def motion(i, axis):
    """(acc m/s^2, gyr deg/s, mag a.u.) of sample i turning about `axis` (0: x, 1: y)."""
    t = i / RATE_HZ
    amp_deg = 40.0
    w_hz = 0.5
    if t < 1.0:
        theta, w = 0.0, 0.0
    else:
        tm = t - 1.0
        theta = math.radians(amp_deg) * (1 - math.cos(2 * math.pi * w_hz * tm)) / 2
        w = math.radians(amp_deg) * math.pi * w_hz * math.sin(2 * math.pi * w_hz * tm)
    noise = 0.002 * math.sin(12.9898 * i + 78.233 * axis)  # small, deterministic
    if axis == 0:
        acc = (noise, G * math.sin(theta), G * math.cos(theta))
        gyr = (math.degrees(w) + 0.1, 0.05, -0.08)
        mag = (0.35, 0.9 * math.cos(theta), -0.9 * math.sin(theta) - 0.2)
    else:
        acc = (-G * math.sin(theta), noise, G * math.cos(theta))
        gyr = (-0.04, math.degrees(w) - 0.12, 0.06)
        mag = (0.9 * math.cos(theta), 0.35, 0.9 * math.sin(theta) - 0.2)
    return acc, gyr, mag


def sample_time_fine(i, offset_us):
    return (START_US + offset_us + (i * 1_000_000) // RATE_HZ) % 2**32


def sdk_export(path, tag, axis, first, count, offset_us, mode_title, columns, mag):
    with open(path, "w", newline="\n") as f:
        f.write("sep=,\n")
        f.write("DeviceTag:,%s%s\n" % (tag, PAD))
        f.write("FirmwareVersion:,2.6.0%s\n" % PAD)
        f.write("AppVersion:,2023.6.0%s\n" % PAD)
        f.write("SyncStatus:,Synced%s\n" % PAD)
        f.write("OutputRate:,%dHz%s\n" % (RATE_HZ, PAD))
        f.write("FilterProfile:,General%s\n" % PAD)
        f.write("Measurement Mode:,%s%s\n" % (mode_title, PAD))
        f.write("StartTime:,2023-07-11 20:06:00.086 +0200%s\n" % PAD)
        f.write("Movella Technologies B. V. 2005-2023,,%s\n" % PAD)
        f.write("\n" + columns + "\n")
        for k in range(count):
            i = first + k
            acc, gyr, m = motion(i, axis)
            values = [str(k + 1), str(sample_time_fine(i, offset_us))] + [java(v) for v in acc + gyr]
            if mag:
                values += [java(v) for v in m]
            f.write(", ".join(values) + "\n")


def app_recording_export(path, tag, axis, first, count, offset_us):
    with open(path, "w", newline="\n") as f:
        f.write("sep=,\n")
        f.write("DeviceTag:,%s%s\n" % (tag, PAD))
        f.write("FirmwareVersion:,2.6.0%s\n" % PAD)
        f.write("AppVersion:,2023.6.0%s\n" % PAD)
        f.write("StartTime:,2023-07-11 20:06:00.086 +0200%s\n" % PAD)
        f.write("Movella Technologies B. V. 2005-2023,,%s\n" % PAD)
        f.write("\nPacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,\n")
        for k in range(count):
            i = first + k
            acc, gyr, _ = motion(i, axis)
            values = [str(k + 1), str(sample_time_fine(i, offset_us))] + [java(v) for v in acc + gyr]
            f.write(", ".join(values) + ", \n")


def euler_export(path):
    with open(path, "w", newline="\n") as f:
        f.write("sep=,\n")
        f.write("DeviceTag:,3%s\n" % PAD)
        f.write("FirmwareVersion:,2.6.0%s\n" % PAD)
        f.write("AppVersion:,2023.6.0%s\n" % PAD)
        f.write("SyncStatus:,Synced%s\n" % PAD)
        f.write("OutputRate:,60Hz%s\n" % PAD)
        f.write("FilterProfile:,General%s\n" % PAD)
        f.write("Measurement Mode:,Extended (Euler)%s\n" % PAD)
        f.write("StartTime:,2023-07-11 20:06:00.086 +0200%s\n" % PAD)
        f.write("Movella Technologies B. V. 2005-2023,,%s\n" % PAD)
        f.write("\nPacketCounter,SampleTimeFine,Euler_X,Euler_Y,Euler_Z,FreeAcc_X,FreeAcc_Y,FreeAcc_Z,Status\n")
        for k in range(5):
            f.write(", ".join([str(k + 1), str(sample_time_fine(k, 0)), "1.5", "-2.25", "90.0",
                               "0.01", "-0.02", "0.03", "0"]) + "\n")


RATE_WITH_MAG = "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z,Mag_X,Mag_Y,Mag_Z"
# 4 s each; the forearm starts 3 samples later and ends 2 earlier, its clock 40 us behind (sync jitter).
sdk_export("upper_rate_quantities_mag.csv", "1", 0, 0, 240, 0, "Rate quantities (with mag)", RATE_WITH_MAG, True)
sdk_export("fore_rate_quantities_mag.csv", "2", 1, 3, 235, 40, "Rate quantities (with mag)", RATE_WITH_MAG, True)
app_recording_export("fore_recording_export.csv", "2", 1, 0, 240, 0)
euler_export("extended_euler.csv")
