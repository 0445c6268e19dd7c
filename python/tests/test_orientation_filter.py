"""elbowcal.OrientationFilter: the batch equals sample by sample bit for bit, runs continue the
state, the options matter, and the result is the C++ filter's (elbow-broad's RMSE on a BROAD trial)."""
import json
import subprocess

import numpy as np
import pytest

import elbowcal
from conftest import shared_data, tool


def motion(n=1500, rate_hz=100.0, seed=3):
    """A smooth rotation with gravity and a field seen from the sensor, plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate_hz
    gyr = np.column_stack([np.sin(0.7 * t), 0.5 * np.cos(1.3 * t), 0.3 * np.sin(0.4 * t)])
    gyr += 0.01 * rng.standard_normal(gyr.shape)
    acc = np.tile([0.0, 0.0, 9.81], (n, 1)) + 0.05 * rng.standard_normal((n, 3))
    mag = np.tile([20.0, 0.0, -40.0], (n, 1)) + 0.5 * rng.standard_normal((n, 3))
    return gyr, acc, mag


@pytest.mark.parametrize("scalar", ["double", "float", "fixed"])
@pytest.mark.parametrize("nine_d", [False, True])
def test_batch_equals_sample_by_sample(scalar, nine_d):
    gyr, acc, mag = motion()
    batch = elbowcal.OrientationFilter(100.0, scalar=scalar).run(gyr, acc, mag if nine_d else None)
    f = elbowcal.OrientationFilter(100.0, scalar=scalar)
    single = np.array([f.update(g, a, m if nine_d else None) for g, a, m in zip(gyr, acc, mag)])
    assert batch.shape == (len(gyr), 4)
    assert np.array_equal(batch.view(np.uint64), single.view(np.uint64))
    assert np.allclose(np.linalg.norm(batch, axis=1), 1.0)
    assert np.array_equal(f.orientation, single[-1])


def test_a_run_continues_the_state_and_reset_restarts():
    gyr, acc, mag = motion()
    whole = elbowcal.OrientationFilter(100.0).run(gyr, acc, mag)
    f = elbowcal.OrientationFilter(100.0)
    parts = np.vstack([f.run(gyr[:700], acc[:700], mag[:700]), f.run(gyr[700:], acc[700:], mag[700:])])
    assert np.array_equal(whole, parts)
    f.reset()
    assert np.array_equal(f.orientation, [1.0, 0.0, 0.0, 0.0])
    assert np.array_equal(f.run(gyr, acc, mag), whole)


def test_params_scalar_and_rate_change_the_result():
    gyr, acc, mag = motion()
    ref = elbowcal.OrientationFilter(100.0).run(gyr, acc, mag)
    p = elbowcal.OrientationFilterParams()
    assert p.tau_acc_s == elbowcal.OrientationFilter(100.0).params.tau_acc_s
    p.tau_acc_s = 1.0
    assert not np.array_equal(elbowcal.OrientationFilter(100.0, params=p).run(gyr, acc, mag), ref)
    assert elbowcal.OrientationFilter(100.0, params=p).params.tau_acc_s == 1.0
    assert not np.array_equal(elbowcal.OrientationFilter(100.0, scalar="fixed").run(gyr, acc, mag), ref)
    assert not np.array_equal(elbowcal.OrientationFilter(50.0).run(gyr, acc, mag), ref)
    assert not np.array_equal(elbowcal.OrientationFilter(100.0).run(gyr, acc), ref)  # 6D


def test_state_accessors():
    f = elbowcal.OrientationFilter(100.0)
    n = 400
    f.run(np.zeros((n, 3)), np.tile([0.0, 0.0, 9.81], (n, 1)))
    assert f.is_resting and not f.mag_disturbed
    assert f.gyro_bias_rad_s.shape == (3,) and f.orientation_6d.shape == (4,)
    f.update([np.nan, 0, 0], [0, 0, 9.81])
    assert f.rejected_inputs == 1
    assert f.rate_hz == 100.0 and f.scalar == "double"


def test_bad_arguments():
    with pytest.raises(ValueError, match=r"^rate_hz: must be a finite sample rate above 1 Hz"):
        elbowcal.OrientationFilter(0.5)
    with pytest.raises(ValueError, match=r"^scalar: must be 'double', 'float' or 'fixed', not 'half'"):
        elbowcal.OrientationFilter(100.0, scalar="half")
    f = elbowcal.OrientationFilter(100.0)
    with pytest.raises(ValueError, match=r"^gyr: shape \(2,\), expected \(3,\)"):
        f.update([0, 0], [0, 0, 9.81])
    with pytest.raises(ValueError, match=r"^acc: shape \(9, 3\), expected \(N, 3\) with N = 10"):
        f.run(np.zeros((10, 3)), np.zeros((9, 3)))
    with pytest.raises(TypeError, match=r"^mag: dtype"):
        f.update([0, 0, 0], [0, 0, 9.81], mag=np.array(["a", "b", "c"]))


def broad_rmse(quats, ref, movement):
    """The BROAD error metric as tools/broad/src/metric.cpp: q_err = q_est * conj(q_ref)."""
    w1, x1, y1, z1 = quats.T
    w2, x2, y2, z2 = ref.T * np.array([[1.0], [-1.0], [-1.0], [-1.0]])
    w = w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2
    z = w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2
    x = w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2
    y = w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2
    n = np.sqrt(w * w + x * x + y * y + z * z)
    w, z = w / n, z / n
    use = movement.astype(bool) & np.isfinite(ref).all(axis=1)
    total = 2.0 * np.degrees(np.arccos(np.minimum(1.0, np.abs(w[use]))))
    heading = 2.0 * np.degrees(np.arctan2(np.abs(z[use]), np.abs(w[use])))
    incl = 2.0 * np.degrees(np.arccos(np.minimum(1.0, np.sqrt(w[use] ** 2 + z[use] ** 2))))
    return {k: float(np.sqrt(np.mean(v * v))) for k, v in
            (("total_deg", total), ("heading_deg", heading), ("inclination_deg", incl))}


@pytest.mark.parametrize("mode", ["9d", "6d"])
def test_equals_the_cpp_filter_on_a_broad_trial(mode):
    h5py = pytest.importorskip("h5py", reason="python3-h5py is not installed")
    trial = shared_data("broad", "05_undisturbed_slow_rotation_with_breaks_B.hdf5")
    broad = tool("elbow-broad")
    out = subprocess.run([str(broad), "--json", "--mode", mode, str(trial)], check=True, capture_output=True,
                         text=True).stdout.splitlines()
    expected = json.loads(out[0])
    with h5py.File(trial, "r") as f:
        rate = float(f.attrs["sampling_rate"])
        gyr, acc, mag = (np.asarray(f[k], dtype=np.float64) for k in ("imu_gyr", "imu_acc", "imu_mag"))
        ref = np.asarray(f["opt_quat"], dtype=np.float64)
        movement = np.asarray(f["movement"])
    quats = elbowcal.OrientationFilter(rate).run(gyr, acc, mag if mode == "9d" else None)
    got = broad_rmse(quats, ref, movement)
    keys = ["inclination_deg"] + (["total_deg", "heading_deg"] if mode == "9d" else [])
    for key in keys:  # elbow-broad prints 6 decimals
        assert abs(got[key] - expected[key]) <= 0.5e-6 + 1e-9, (key, got[key], expected[key])
    assert expected["inclination_deg"] > 0.1  # a real figure, not a vacuous zero
