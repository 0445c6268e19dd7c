"""Reads the recording CSV and the output CSV into numpy arrays, for the tests (the format:
docs/recording-format.md, docs/replay.md). Comment lines start with '#'; an empty cell is NaN."""
import csv

import numpy as np


def read_csv(path):
    """Returns (columns, data rows): a dict name -> list of the cells' text, and the 1-based line of
    the first data row."""
    with open(path, newline="") as f:
        lines = f.read().splitlines()
    i = 0
    while i < len(lines) and lines[i].lstrip().startswith("#"):
        i += 1
    reader = csv.reader(lines[i:])
    header = [h.strip() for h in next(reader)]
    cells = {h: [] for h in header}
    for row in reader:
        for h, v in zip(header, row):
            cells[h].append(v.strip())
    return cells, i + 2


def numbers(texts):
    return np.array([float(v) if v != "" else np.nan for v in texts], dtype=np.float64)


def read_recording(path):
    """The arrays elbowcal.track() takes, plus the truth columns present, from a recording CSV."""
    cells, first_line = read_csv(path)
    out = {"t": numbers(cells["t"]), "first_data_line": first_line}
    for name in ("gyr1", "acc1", "gyr2", "acc2", "mag1", "mag2", "flexion_axis_true", "pronation_axis_true"):
        if name + "_x" in cells:
            out[name] = np.column_stack([numbers(cells[name + "_" + a]) for a in "xyz"])
    for name in ("flexion_true_deg", "pronation_true_deg", "rezero"):
        if name in cells:
            out[name] = numbers(cells[name])
    return out
