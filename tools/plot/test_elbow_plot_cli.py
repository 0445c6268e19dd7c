#!/usr/bin/python3
"""End-to-end test of elbow-plot on a short elbow-sim run through elbow-replay (CTest: plot_cli).

  test_elbow_plot_cli.py --bin BUILD/tools [--plot tools/plot/elbow_plot.py]

Checks: a PNG figure and a PDF report are written and are non-trivial (valid signature, size, and the
PNG has many distinct colours, i.e. curves were drawn); -o never overwrites an existing file (exit 1,
the file untouched); an output CSV missing a column fails (exit 1) with a message naming the file,
the line and the column; an unreadable file fails naming it.
"""
import argparse
import os
import subprocess
import sys
import tempfile
import unittest
import zlib

ARGS = None


def run(cmd):
    return subprocess.run(cmd, capture_output=True, text=True, timeout=300)


def png_distinct_colours(path):
    """Distinct RGB(A) pixel values of an 8-bit non-interlaced RGB/RGBA PNG (matplotlib's Agg output)."""
    with open(path, "rb") as f:
        data = f.read()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    pos, idat, width, height, channels = 8, b"", 0, 0, 0
    while pos < len(data):
        length = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + length]
        if kind == b"IHDR":
            width, height = int.from_bytes(body[0:4], "big"), int.from_bytes(body[4:8], "big")
            channels = {2: 3, 6: 4}[body[9]]
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    raw = zlib.decompress(idat)
    stride = width * channels
    colours = set()
    prev = bytearray(stride)
    for y in range(height):
        f = raw[y * (stride + 1)]
        line = bytearray(raw[y * (stride + 1) + 1:(y + 1) * (stride + 1)])
        for i in range(stride):  # undo the PNG filter of this scanline
            a = line[i - channels] if i >= channels else 0
            b = prev[i]
            c = prev[i - channels] if i >= channels else 0
            if f == 1:
                line[i] = (line[i] + a) & 255
            elif f == 2:
                line[i] = (line[i] + b) & 255
            elif f == 3:
                line[i] = (line[i] + (a + b) // 2) & 255
            elif f == 4:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                line[i] = (line[i] + (a if pa <= pb and pa <= pc else b if pb <= pc else c)) & 255
        if y % 4 == 0:
            colours.update(bytes(line[i:i + channels]) for i in range(0, stride, channels * 2))
        prev = line
    return width, height, len(colours)


class ElbowPlotCli(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.tmp = tempfile.TemporaryDirectory(prefix="elbow-plot-test.")
        d = cls.tmp.name
        cls.rec = os.path.join(d, "rec.csv")
        cls.out = os.path.join(d, "out.csv")
        cls.summary = os.path.join(d, "summary.json")
        r = run([os.path.join(ARGS.bin, "elbow-sim"), "-o", cls.rec, "--duration", "16", "--seed", "4"])
        assert r.returncode == 0, r.stderr
        r = run([os.path.join(ARGS.bin, "elbow-replay"), cls.rec, "-o", cls.out, "--quiet",
                 "--summary-json", cls.summary])
        assert r.returncode == 0, r.stderr

    @classmethod
    def tearDownClass(cls):
        cls.tmp.cleanup()

    def plot(self, *args):
        return run([sys.executable, ARGS.plot, *args])

    def path(self, name):
        return os.path.join(self.tmp.name, name)

    def test_png_figure_is_written_and_has_curves(self):
        fig = self.path("fig.png")
        r = self.plot(self.out, self.rec, "-o", fig)
        self.assertEqual(r.returncode, 0, r.stderr)
        self.assertEqual(r.stdout.strip(), fig)  # the path is printed
        self.assertGreater(os.path.getsize(fig), 50_000)
        width, height, colours = png_distinct_colours(fig)
        self.assertGreaterEqual((width, height), (1000, 900))
        self.assertGreater(colours, 100)  # a blank or single-colour image has a handful

    def test_pdf_report_is_written(self):
        report = self.path("report.pdf")
        r = self.plot("--report", self.out, self.rec, "--summary", self.summary, "-o", report)
        self.assertEqual(r.returncode, 0, r.stderr)
        with open(report, "rb") as f:
            data = f.read()
        self.assertTrue(data.startswith(b"%PDF-"))
        self.assertIn(b"%%EOF", data[-64:])
        self.assertGreater(len(data), 20_000)
        self.assertEqual(data.count(b"/Type /Page\n") + data.count(b"/Type /Page "), 1)  # one page

    def test_existing_output_is_not_overwritten(self):
        fig = self.path("exists.png")
        with open(fig, "w") as f:
            f.write("keep me")
        r = self.plot(self.out, "-o", fig)
        self.assertEqual(r.returncode, 1)
        self.assertIn("exists", r.stderr)
        with open(fig) as f:
            self.assertEqual(f.read(), "keep me")

    def test_missing_column_fails_naming_file_line_and_column(self):
        bad = self.path("no_quality.csv")
        with open(self.out) as src, open(bad, "w") as dst:
            for line in src:
                cells = line.rstrip("\n").split(",")
                dst.write(",".join(cells[:11] + cells[12:]) + "\n")  # drop column 12, quality
        fig = self.path("never.png")
        r = self.plot(bad, "-o", fig)
        self.assertEqual(r.returncode, 1)
        self.assertIn(f"{bad} line 1", r.stderr)
        self.assertIn("quality", r.stderr)
        self.assertFalse(os.path.exists(fig))

    def test_replay_summary_rom_equals_elbow_plot(self):
        # elbow-replay's "rom" (C++ RangeOfMotion) and elbow-plot's rom_stats on the printed CSV: one
        # definition. Percentiles to the C++ histogram's half bin (0.005 deg) plus the CSV's rounding.
        import importlib.util
        import json
        spec = importlib.util.spec_from_file_location("elbow_plot", ARGS.plot)
        ep = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(ep)
        with open(self.summary) as f:
            rom = json.load(f)["rom"]
        out, _ = ep.read_csv(self.out, ep.OUTPUT_REQUIRED, ep.OUTPUT_NUMERIC)
        py = ep.rom_stats(out["t"], out["flexion_deg"], out["pronation_deg"], out["state"])
        self.assertGreater(rom["flexion_rows"], 500)
        self.assertGreater(rom["flexion_repetitions"], 2)
        for key, value in rom.items():
            with self.subTest(key=key):
                self.assertIn(key, py)
                if key.endswith("_rows") or key == "flexion_repetitions":
                    self.assertEqual(value, py[key])
                elif key.endswith("_s"):
                    self.assertAlmostEqual(value, py[key], delta=1e-6)
                else:
                    self.assertAlmostEqual(value, py[key], delta=0.0051 if "_p" in key else 1e-4)

    def test_unreadable_file_fails_naming_it(self):
        missing = self.path("nonexistent.csv")
        r = self.plot(missing, "-o", self.path("never2.png"))
        self.assertEqual(r.returncode, 1)
        self.assertIn(f"{missing}: cannot read", r.stderr)


if __name__ == "__main__":
    parser = argparse.ArgumentParser()
    parser.add_argument("--bin", required=True, help="directory with the built elbow-sim and elbow-replay")
    parser.add_argument("--plot", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "elbow_plot.py"))
    ARGS, rest = parser.parse_known_args()
    unittest.main(argv=[sys.argv[0]] + rest)
