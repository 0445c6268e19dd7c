"""Shared fixtures: the built tools (ELBOWCAL_BIN), the shared data (ELBOWCAL_SHARED_DATA) and
recordings made by the built elbow-sim. CTest sets the environment (python/CMakeLists.txt)."""
import os
import pathlib
import subprocess
import sys

import pytest

sys.path.insert(0, str(pathlib.Path(__file__).parent))


def tool(name):
    bin_dir = os.environ.get("ELBOWCAL_BIN")
    if not bin_dir:
        pytest.skip("ELBOWCAL_BIN is not set (run the suite through ctest)")
    path = pathlib.Path(bin_dir) / name
    if not path.exists():
        pytest.skip(f"{path} is not built")
    return path


def shared_data(*parts):
    root = os.environ.get("ELBOWCAL_SHARED_DATA")
    path = pathlib.Path(root, *parts) if root else None
    if path is None or not path.exists():
        pytest.skip(f"shared data {'/'.join(parts)} is absent")
    return path


@pytest.fixture(scope="session")
def sim_recording(tmp_path_factory):
    """A 40 s simulated recording with magnetometers and truth (seed 7)."""
    out = tmp_path_factory.mktemp("sim") / "sim.csv"
    subprocess.run([str(tool("elbow-sim")), "-o", str(out), "--duration", "40", "--seed", "7"], check=True,
                   capture_output=True)
    return out
