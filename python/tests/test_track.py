"""elbowcal.track() gives elbow-replay's numbers: every output column bit for bit (elbow-replay
--full-precision) and the summary's keys that apply to arrays, on simulated recordings (several
options, NaN rows, a gap, a row beyond full scale) and on the real recordings in ../shared/data."""
import json
import pathlib
import subprocess
import warnings

import numpy as np
import pytest

import elbowcal
from conftest import shared_data, tool
from recording_csv import numbers, read_csv, read_recording

TEXT_COLUMNS = {"state", "hold", "heading_source"}
# elbow-replay summary keys that do not apply to arrays: the file's name, its line numbers (the
# module gives first_skipped_row), a cut last line, and the truth columns track() does not take.
REPLAY_ONLY_KEYS = {"input", "first_skipped_line", "last_line_truncated", "truth_axes", "truth_angles"}


def replay(recording, tmp_path, *options):
    out = tmp_path / (recording.stem + ".out.csv")
    summary = tmp_path / (recording.stem + ".summary.json")
    for p in (out, summary):
        if p.exists():
            p.unlink()
    subprocess.run([str(tool("elbow-replay")), str(recording), "-o", str(out), "--summary-json", str(summary),
                    "--full-precision", "--quiet", *options], check=True, capture_output=True)
    cells, _ = read_csv(out)
    return cells, json.loads(summary.read_text())


def track(recording, **kwargs):
    r = read_recording(recording)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = elbowcal.track(r["t"], r["gyr1"], r["acc1"], r["gyr2"], r["acc2"], r.get("mag1"), r.get("mag2"),
                                rezero=r.get("rezero"), **kwargs)
    return result, r["first_data_line"], [w for w in caught if issubclass(w.category, elbowcal.InputWarning)]


def same_bits(a, b):
    """Equal as doubles bit for bit, NaN where the other is NaN."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    nan_a, nan_b = np.isnan(a), np.isnan(b)
    if not np.array_equal(nan_a, nan_b):
        return False, int(np.flatnonzero(nan_a != nan_b)[0])
    diff = np.flatnonzero(a[~nan_a].view(np.uint64) != b[~nan_b].view(np.uint64))
    return diff.size == 0, (int(np.flatnonzero(~nan_a)[diff[0]]) if diff.size else -1)


def to_lines(value, offset):
    """The module's 0-based rows as the replay's file lines (input_checks)."""
    value = json.loads(json.dumps(value))
    for gap in value["gaps"]:
        gap["line"] += offset
    if value["first_beyond_full_scale_line"] is not None:
        value["first_beyond_full_scale_line"] += offset
    return value


def assert_same(recording, tmp_path, replay_options, **track_kwargs):
    """The module's arguments are options to elbow-replay: side and heading are given explicitly."""
    options = ["--side", track_kwargs.get("side", "right"), "--heading", track_kwargs.get("heading", "auto")]
    cells, replay_summary = replay(recording, tmp_path, *options, *replay_options)
    result, first_line, caught = track(recording, **track_kwargs)
    assert list(elbowcal.OUTPUT_COLUMNS) == list(cells.keys())
    n = len(cells["t"])
    for column in elbowcal.OUTPUT_COLUMNS:
        got = result[column]
        assert got.shape == (n,), column
        if column in TEXT_COLUMNS:
            assert got.dtype.kind == "U", column
            mismatch = np.flatnonzero(got != np.array(cells[column]))
            assert mismatch.size == 0, f"{column}: row {mismatch[0]}: {got[mismatch[0]]!r} != {cells[column][mismatch[0]]!r}"
        else:
            ok, row = same_bits(got, numbers(cells[column]))
            assert ok, f"{column}: row {row}: {got[row]!r} != {cells[column][row]!r}"

    summary = result["summary"]
    missing = set(replay_summary) - set(summary) - REPLAY_ONLY_KEYS
    assert not missing, f"elbow-replay's summary has keys the module lacks: {sorted(missing)}"
    for key, value in summary.items():
        if key == "first_skipped_row":
            expected = replay_summary["first_skipped_line"]
            assert (value is None) == (expected is None)
            continue
        assert key in replay_summary, f"summary key {key} is not elbow-replay's"
        if key == "input_checks":
            value = to_lines(value, first_line)
        if key == "warnings":  # the messages name the file and its lines; the checks must agree
            assert [w["check"] for w in value] == [w["check"] for w in replay_summary[key]]
            continue
        assert value == replay_summary[key], key
    assert [str(w.message) for w in caught] == [w["message"] for w in summary["warnings"]]
    return result, replay_summary


def test_sim_default_options(sim_recording, tmp_path):
    result, summary = assert_same(sim_recording, tmp_path, [])
    # Not a vacuous comparison: the run tracked and gave angles.
    assert summary["converged"] and np.isfinite(result["flexion_deg"]).sum() > 1000
    assert "tracking" in set(result["state"])


def test_sim_6d_left_zero_at(sim_recording, tmp_path):
    result, summary = assert_same(sim_recording, tmp_path, ["--zero-at", "1.5"],
                                  side="left", heading="6d", zero_at=1.5)
    assert summary["side"] == "left" and summary["heading"] == "6d"


def test_sim_9d(sim_recording, tmp_path):
    assert_same(sim_recording, tmp_path, [], heading="9d")


def test_sim_6d_without_magnetometers(tmp_path):
    rec = tmp_path / "nomag.csv"
    subprocess.run([str(tool("elbow-sim")), "-o", str(rec), "--duration", "25", "--seed", "11", "--no-mag"],
                   check=True, capture_output=True)
    assert_same(rec, tmp_path, [])


def test_nan_rows_a_gap_and_full_scale(sim_recording, tmp_path):
    """Rows with NaN (skipped), a gap in time (the tracker starts afresh) and a gyro beyond full scale."""
    lines = sim_recording.read_text().splitlines()
    first = next(i for i, l in enumerate(lines) if not l.startswith("#"))
    header = lines[first].split(",")
    col = {h: i for i, h in enumerate(header)}
    rows = [l.split(",") for l in lines[first + 1:]]
    rows[300][col["gyr1_y"]] = "nan"
    rows[301][col["acc2_z"]] = "inf"
    rows[900][col["gyr2_x"]] = "1000"  # rad/s: beyond any gyro's full scale
    for r in rows[2000:]:
        r[col["t"]] = repr(float(r[col["t"]]) + 3.0)
    edited = tmp_path / "edited.csv"
    edited.write_text("\n".join(lines[:first + 1] + [",".join(r) for r in rows]) + "\n")
    result, summary = assert_same(edited, tmp_path, [], nonfinite="skip")
    assert summary["skipped_nan_rows"] == 2
    assert summary["input_checks"]["gap_count"] == 1
    assert summary["input_checks"]["beyond_full_scale_rows"] == 1
    assert result["summary"]["first_skipped_row"] == 300
    assert result["hold"][300] == "bad_sample" and result["hold"][900] == "bad_sample"


def test_a_rezero_column(tmp_path):
    """The recording's rezero column (elbowd's raw log): re-zero before that row's tick; the next still
    pose (a still phase at 20-24 s) becomes the zero."""
    rec = tmp_path / "still.csv"
    subprocess.run([str(tool("elbow-sim")), "-o", str(rec), "--duration", "35", "--seed", "4", "--phase",
                    "still:20:4"], check=True, capture_output=True)
    lines = rec.read_text().splitlines()
    first = next(i for i, l in enumerate(lines) if not l.startswith("#"))
    rows = [l + (",rezero" if i == 0 else ",1" if i in (1500, 1700) else ",0" if i % 2 else ",")
            for i, l in enumerate(lines[first:])]
    edited = tmp_path / "rezero.csv"
    edited.write_text("\n".join(lines[:first] + rows) + "\n")
    result, summary = assert_same(edited, tmp_path, [])
    assert summary["rezeros"] == 2 and result["summary"]["rezeros"] == 2
    # It changed the run: the zero pose is the later still phase, not the start's.
    assert track(rec)[0]["summary"]["zero_pose_t_s"] < 5.0
    assert result["summary"]["zero_pose_t_s"] > 20.0


@pytest.mark.parametrize("relative", ["arm/qmt_right_arm.csv", "rig/openaxes_circle-100.csv"])
def test_real_recordings(relative, tmp_path):
    rec = shared_data(*relative.split("/"))
    assert_same(rec, tmp_path, [], nonfinite="skip")


def test_the_rate_comes_from_t(tmp_path):
    rec = tmp_path / "rate50.csv"
    subprocess.run([str(tool("elbow-sim")), "-o", str(rec), "--duration", "20", "--seed", "2", "--rate", "50"],
                   check=True, capture_output=True)
    result, summary = assert_same(rec, tmp_path, [])
    assert summary["sample_rate_hz"] == pytest.approx(50.0)
