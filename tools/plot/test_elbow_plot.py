#!/usr/bin/python3
"""Unit tests of elbow-plot's range-of-motion and repetition computation and its CSV reader
(python3 -m unittest; CTest: plot_unit)."""
import os
import sys
import tempfile
import unittest

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import elbow_plot as ep  # noqa: E402


class PeakProminence(unittest.TestCase):
    def test_prominence_of_a_simple_peak(self):
        peaks, proms = ep.peak_prominences([0, 1, 5, 2, 3, 0])
        self.assertEqual(list(peaks), [2, 4])
        self.assertEqual(list(proms), [5.0, 1.0])  # the 3 is bounded by the 2 on its left

    def test_plateau_counts_once_at_its_middle(self):
        peaks, proms = ep.peak_prominences([0, 4, 4, 4, 0])
        self.assertEqual(list(peaks), [2])
        self.assertEqual(list(proms), [4.0])

    def test_edges_are_not_peaks(self):
        peaks, _ = ep.peak_prominences([9, 1, 2, 1, 9])
        self.assertEqual(list(peaks), [2])

    def test_shoulder_prominence_uses_the_higher_base(self):
        # The 6 at index 3: the nearest higher sample is the 10 on the left; between them the minimum is
        # 2, to the right (edge) the minimum is 0: prominence 6 - 2 = 4.
        _, proms = ep.peak_prominences([0, 10, 2, 6, 0])
        self.assertEqual(list(proms), [10.0, 4.0])


class Repetitions(unittest.TestCase):
    def flexion_cycles(self, n, amplitude=40.0, noise=0.5, seed=3):
        t = np.arange(0, n * 2.0, 0.01)  # 0.5 Hz: one repetition per 2 s
        rng = np.random.default_rng(seed)
        return 60.0 - amplitude * np.cos(2 * np.pi * 0.5 * t) + rng.normal(0, noise, len(t))

    def test_counts_noisy_cycles(self):
        count, peaks = ep.count_repetitions(self.flexion_cycles(7))
        self.assertEqual(count, 7)
        self.assertEqual(len(peaks), 7)

    def test_small_wiggles_are_not_repetitions(self):
        count, _ = ep.count_repetitions(self.flexion_cycles(7, amplitude=5.0))  # 10 deg peak to peak
        self.assertEqual(count, 0)

    def test_prominence_is_the_threshold(self):
        x = self.flexion_cycles(5, amplitude=12.0, noise=0.0)  # 24 deg peak to peak
        self.assertEqual(ep.count_repetitions(x, 20.0)[0], 5)
        self.assertEqual(ep.count_repetitions(x, 30.0)[0], 0)

    def test_gaps_split_runs(self):
        x = self.flexion_cycles(6, noise=0.0)
        x[250:450] = np.nan  # one peak (at 3 s, index 300... ) falls in the gap
        count, peaks = ep.count_repetitions(x)
        self.assertTrue(all(not (250 <= p < 450) for p in peaks))
        self.assertEqual(count, 5)

    def test_equals_the_peaks_of_the_prominence(self):
        # Without exact ties the rise-and-fall rule gives exactly the peaks of that prominence.
        rng = np.random.default_rng(11)
        total = 0
        for _ in range(200):
            x = np.cumsum(rng.normal(0, 5, rng.integers(3, 300)))
            _, proms = ep.peak_prominences(x)
            expected = int(np.count_nonzero(proms >= 20.0))
            self.assertEqual(ep.count_repetitions(x, 20.0)[0], expected)
            total += expected
        self.assertGreater(total, 100)

    def test_equal_peaks_without_a_deep_dip_count_once(self):
        self.assertEqual(ep.count_repetitions([20, 50, 40, 50, 20, 10])[0], 1)
        self.assertEqual(ep.count_repetitions([20, 50, 25, 50, 20, 10])[0], 2)

    def test_all_nan(self):
        self.assertEqual(ep.count_repetitions([np.nan] * 10), (0, []))


class RomStats(unittest.TestCase):
    def test_min_max_range_percentiles_over_rows_with_angles(self):
        t = np.arange(0, 1.01, 0.01)  # 101 rows
        flex = np.linspace(0, 100, 101)
        pron = np.full(101, np.nan)
        pron[50:] = np.linspace(-30, 20, 51)
        flex[:10] = np.nan  # no angle: ignored
        state = ["calibrating"] * 10 + ["tracking"] * 91
        rom = ep.rom_stats(t, flex, pron, state)
        self.assertEqual(rom["flexion_rows"], 91)
        self.assertAlmostEqual(rom["flexion_min_deg"], 10.0)
        self.assertAlmostEqual(rom["flexion_max_deg"], 100.0)
        self.assertAlmostEqual(rom["flexion_range_deg"], 90.0)
        self.assertAlmostEqual(rom["flexion_p5_deg"], 10.0 + 0.05 * 90.0)
        self.assertAlmostEqual(rom["flexion_p95_deg"], 10.0 + 0.95 * 90.0)
        self.assertEqual(rom["pronation_rows"], 51)
        self.assertAlmostEqual(rom["pronation_min_deg"], -30.0)
        self.assertAlmostEqual(rom["pronation_range_deg"], 50.0)
        self.assertAlmostEqual(rom["tracking_s"], 0.91)
        self.assertAlmostEqual(rom["with_angles_s"], 0.91)
        self.assertEqual(rom["flexion_repetitions"], 0)  # monotonic: no peak

    def test_no_angles(self):
        t = np.arange(0, 1, 0.01)
        nan = np.full(len(t), np.nan)
        rom = ep.rom_stats(t, nan, nan, ["calibrating"] * len(t))
        self.assertIsNone(rom["flexion_min_deg"])
        self.assertIsNone(rom["pronation_p95_deg"])
        self.assertEqual(rom["tracking_s"], 0.0)
        self.assertEqual(rom["flexion_repetitions"], 0)


class ReadCsv(unittest.TestCase):
    def write(self, text):
        f = tempfile.NamedTemporaryFile("w", suffix=".csv", delete=False)
        f.write(text)
        f.close()
        self.addCleanup(os.unlink, f.name)
        return f.name

    def test_empty_cells_are_nan_and_comments_skipped(self):
        path = self.write("# a comment\nt,flexion_deg,state\n0,,zeroing\n0.01,12.5,tracking\n")
        cols, n = ep.read_csv(path, ["t", "flexion_deg", "state"], ["t", "flexion_deg"])
        self.assertEqual(n, 2)
        self.assertTrue(np.isnan(cols["flexion_deg"][0]))
        self.assertEqual(cols["flexion_deg"][1], 12.5)
        self.assertEqual(cols["state"], ["zeroing", "tracking"])

    def test_missing_column_names_file_line_and_column(self):
        path = self.write("# c\nt,state\n0,zeroing\n")
        with self.assertRaises(ep.InputError) as e:
            ep.read_csv(path, ["t", "flexion_deg", "state"], ["t"])
        self.assertIn(f"{path} line 2", str(e.exception))
        self.assertIn("flexion_deg", str(e.exception))

    def test_bad_number_names_the_line(self):
        path = self.write("t,flexion_deg\n0,1\n0.01,abc\n")
        with self.assertRaises(ep.InputError) as e:
            ep.read_csv(path, ["t"], ["t", "flexion_deg"])
        self.assertIn(f"{path} line 3", str(e.exception))
        self.assertIn("'abc'", str(e.exception))

    def test_unreadable_file(self):
        with self.assertRaises(ep.InputError) as e:
            ep.read_csv("/nonexistent/out.csv", ["t"], ["t"])
        self.assertIn("/nonexistent/out.csv: cannot read", str(e.exception))


class Onset(unittest.TestCase):
    def test_onset_from_gyros_after_zeroing(self):
        t = np.arange(0, 3, 0.01)
        state = ["zeroing"] * 100 + ["calibrating"] * 200
        out = {"t": t, "state": state}
        rec = {"t": t}
        for i in (1, 2):
            for c in "xyz":
                rec[f"gyr{i}_{c}"] = np.zeros(len(t))
        rec["gyr1_x"][50] = 1.0  # during zeroing: not the onset
        rec["gyr2_z"][180:] = 0.5
        times = ep.find_times(out, rec, None)
        self.assertAlmostEqual(times["onset"][0], 1.80)
        self.assertAlmostEqual(times["zero"][0], 1.00)
        self.assertIsNone(times["converged"])

    def test_summary_wins(self):
        t = np.arange(0, 1, 0.01)
        out = {"t": t, "state": ["tracking"] * len(t)}
        s = {"motion_started": True, "motion_onset_t_s": 0.3, "zero_pose_taken": True, "zero_pose_t_s": 0.1,
             "converged": True, "converged_t_s": 0.7}
        times = ep.find_times(out, None, s)
        self.assertEqual((times["onset"][0], times["zero"][0], times["converged"][0]), (0.3, 0.1, 0.7))


class SignAlignment(unittest.TestCase):
    def test_truth_flipped_to_the_final_estimate(self):
        est = np.array([[np.nan] * 3, [0.0, -1.0, 0.0]])
        truth = np.array([[0.0, 1.0, 0.0], [0.0, 1.0, 0.0]])
        self.assertEqual(ep.sign_aligned_truth(est, truth)[1, 1], -1.0)
        self.assertEqual(ep.sign_aligned_truth(-est, truth)[1, 1], 1.0)


if __name__ == "__main__":
    unittest.main()
