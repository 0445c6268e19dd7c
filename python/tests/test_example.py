"""docs/python.md's worked examples run as written: the short snippet (the first python block) and
python/examples/track_recording.py (with its figure); their RMSE and range of motion are
elbow-replay's."""
import json
import os
import pathlib
import re
import subprocess
import sys

import pytest

from conftest import tool

ROOT = pathlib.Path(__file__).resolve().parents[2]


def run(script, *args):
    env = dict(os.environ)
    return subprocess.run([sys.executable, str(script), *map(str, args)], check=True, capture_output=True, text=True,
                          env=env).stdout


def replay_summary(recording, tmp_path):
    summary = tmp_path / "replay.json"
    subprocess.run([str(tool("elbow-replay")), str(recording), "-o", str(tmp_path / "replay.csv"), "--summary-json",
                    str(summary), "--quiet"], check=True, capture_output=True)
    return json.loads(summary.read_text())


def test_the_docs_snippet_runs(sim_recording, tmp_path):
    text = (ROOT / "docs" / "python.md").read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S)
    assert block, "docs/python.md has no python block"
    script = tmp_path / "snippet.py"
    script.write_text(block.group(1))
    out = run(script, sim_recording)
    s = replay_summary(sim_recording, tmp_path)
    assert f"flexion RMSE {s['truth_angles']['tracking']['flexion_rmse_deg']:.3f} deg" in out
    assert f"flexion range {s['rom']['flexion_range_deg']:.1f} deg" in out


def test_the_example_script_runs_and_draws(sim_recording, tmp_path):
    figure = tmp_path / "angles.png"
    out = run(ROOT / "python" / "examples" / "track_recording.py", sim_recording, "--plot", figure)
    s = replay_summary(sim_recording, tmp_path)
    acc = s["truth_angles"]["tracking"]
    assert f"flexion RMSE {acc['flexion_rmse_deg']:.3f} deg over {acc['rows_with_angles']} tracking rows" in out
    assert f"pronation RMSE {acc['pronation_rmse_deg']:.3f} deg" in out
    assert f"{s['rom']['flexion_repetitions']} flexion repetitions" in out
    assert figure.stat().st_size > 10000
    # never overwrites
    again = subprocess.run([sys.executable, str(ROOT / "python" / "examples" / "track_recording.py"),
                            str(sim_recording), "--plot", str(figure)], capture_output=True, text=True)
    assert again.returncode != 0 and "never overwritten" in again.stderr


def test_the_example_simulates(tmp_path):
    out = run(ROOT / "python" / "examples" / "track_recording.py", "--sim", tool("elbow-sim"))
    assert "axes converged" in out and "flexion RMSE" in out
