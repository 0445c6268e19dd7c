"""elbowcal.track()'s input validation: clear Python exceptions naming the argument and the row, the
input checks' errors and warnings, and the options."""
import numpy as np
import pytest

import elbowcal


def still_arrays(n=300, rate_hz=100.0):
    t = np.arange(n) / rate_hz
    gyr = np.zeros((n, 3))
    acc = np.tile([0.0, 0.0, 9.81], (n, 1))
    return t, gyr, acc.copy(), gyr.copy(), acc.copy()


def test_a_still_recording_runs_and_zeroes():
    result = elbowcal.track(*still_arrays())
    assert set(elbowcal.OUTPUT_COLUMNS) <= set(result)
    assert result["t"].dtype == np.float64 and result["t"].shape == (300,)
    assert result["summary"]["zero_pose_taken"]
    assert np.isnan(result["flexion_deg"]).all()  # no motion: no axes, no angles
    assert result["summary"]["sample_rate_hz"] == pytest.approx(100.0)


def test_lists_and_integer_arrays_are_accepted():
    t, g1, a1, g2, a2 = still_arrays(200)
    ref = elbowcal.track(t, g1, a1, g2, a2)
    got = elbowcal.track(list(t), g1.tolist(), a1.astype(np.float32), g2.astype(np.int64), a2)
    assert np.array_equal(ref["quality"], got["quality"])


@pytest.mark.parametrize("index,name", [(1, "gyr1"), (2, "acc1"), (3, "gyr2"), (4, "acc2")])
def test_a_wrong_shape_names_the_argument(index, name):
    args = list(still_arrays())
    args[index] = args[index][:, :2]
    with pytest.raises(ValueError, match=rf"^{name}: shape \(300, 2\), expected \(N, 3\) with N = 300"):
        elbowcal.track(*args)


def test_a_wrong_row_count_names_the_argument():
    args = list(still_arrays())
    args[4] = args[4][:-1]
    with pytest.raises(ValueError, match=r"^acc2: shape \(299, 3\), expected \(N, 3\) with N = 300"):
        elbowcal.track(*args)
    args = list(still_arrays())
    with pytest.raises(ValueError, match=r"^mag1: shape \(10, 3\)"):
        elbowcal.track(*args, mag1=np.ones((10, 3)), mag2=np.ones((300, 3)))


def test_t_must_be_one_dimensional_and_not_empty():
    args = list(still_arrays())
    args[0] = args[0].reshape(-1, 1)
    with pytest.raises(ValueError, match=r"^t: shape \(300, 1\), expected \(N,\)"):
        elbowcal.track(*args)
    with pytest.raises(ValueError, match=r"^t: no rows"):
        elbowcal.track(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 3)))


@pytest.mark.parametrize("bad", [np.array(["a"] * 300), np.zeros(300, dtype=bool), np.zeros(300, dtype=complex)])
def test_a_non_number_dtype_is_a_type_error(bad):
    args = list(still_arrays())
    args[0] = bad
    with pytest.raises(TypeError, match=r"^t: dtype \S+ is not a real number type"):
        elbowcal.track(*args)


def test_none_for_a_required_array():
    args = list(still_arrays())
    args[2] = None
    with pytest.raises(TypeError, match=r"^acc1: required"):
        elbowcal.track(*args)


def test_a_non_finite_value_names_argument_row_and_column():
    args = list(still_arrays())
    args[3][17, 2] = np.nan
    with pytest.raises(ValueError, match=r"^gyr2: row 17, column 2 \(gyr2_z\) is nan.*nonfinite='skip'"):
        elbowcal.track(*args)
    args = list(still_arrays())
    args[0][5] = np.inf
    with pytest.raises(ValueError, match=r"^t: row 5 is inf"):
        elbowcal.track(*args)
    # skip: the row is not ticked, as elbow-replay skips it
    args = list(still_arrays())
    args[3][17, 2] = np.nan
    result = elbowcal.track(*args, nonfinite="skip")
    assert result["hold"][17] == "bad_sample" and result["summary"]["skipped_nan_rows"] == 1
    assert result["summary"]["ticks"] == 299


def test_t_must_increase_strictly():
    args = list(still_arrays())
    args[0][40] = args[0][39]
    with pytest.raises(ValueError, match=r"^t: row 40 \(t = 0\.39\) is not after row 39 \(t = 0\.39\)"):
        elbowcal.track(*args)


def test_options_are_checked():
    args = still_arrays()
    with pytest.raises(ValueError, match=r"^side: must be 'left' or 'right', not 'up'"):
        elbowcal.track(*args, side="up")
    with pytest.raises(ValueError, match=r"^heading: must be '6d', '9d' or 'auto', not '7d'"):
        elbowcal.track(*args, heading="7d")
    with pytest.raises(ValueError, match=r"^heading '9d' needs both magnetometers"):
        elbowcal.track(*args, heading="9d")
    with pytest.raises(ValueError, match=r"^zero_at: must be a finite time"):
        elbowcal.track(*args, zero_at=float("nan"))
    with pytest.raises(TypeError, match=r"^zero_at: must be a time in seconds"):
        elbowcal.track(*args, zero_at="soon")
    with pytest.raises(ValueError, match=r"^nonfinite: must be 'raise' or 'skip'"):
        elbowcal.track(*args, nonfinite="drop")


def test_rezero_must_be_zero_or_one():
    args = still_arrays()
    flags = np.zeros(300)
    flags[100] = 2
    with pytest.raises(ValueError, match=r"^rezero: row 100 is 2\.0; it must be 0 or 1"):
        elbowcal.track(*args, rezero=flags)
    with pytest.raises(ValueError, match=r"^rezero: shape \(299,\), expected \(N,\) with N = 300"):
        elbowcal.track(*args, rezero=np.zeros(299))
    flags = np.zeros(300, dtype=bool)
    flags[200] = True
    s = elbowcal.track(*args, rezero=flags)["summary"]
    assert s["rezeros"] == 1 and s["zero_pose_t_s"] > 2.0  # the zero was taken again after row 200


def test_t_in_milliseconds_is_the_input_checks_error():
    t, g1, a1, g2, a2 = still_arrays()
    with pytest.raises(ValueError, match=r"t looks like milliseconds"):
        elbowcal.track(t * 1000.0, g1, a1, g2, a2)


def test_acc_in_g_is_the_input_checks_error():
    t, g1, a1, g2, a2 = still_arrays()
    with pytest.raises(ValueError, match=r"accelerometers look like g"):
        elbowcal.track(t, g1, a1 / 9.81, g2, a2 / 9.81)


def test_a_gap_is_a_warning_and_restarts_the_tracker():
    t, g1, a1, g2, a2 = still_arrays(400)
    t[200:] += 5.0
    with pytest.warns(elbowcal.InputWarning, match=r"1 gap in time"):
        result = elbowcal.track(t, g1, a1, g2, a2)
    s = result["summary"]
    assert s["input_checks"]["gap_count"] == 1 and s["input_checks"]["gaps"][0]["line"] == 200
    assert [w["check"] for w in s["warnings"]] == ["gap"]
    # The tracker started afresh: the zero pose is the second stretch's.
    assert s["zero_pose_t_s"] > t[200]
