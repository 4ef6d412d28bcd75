"""Same scenario and seed → the same round, attempt for attempt, whatever ran before.

Issue 16: the released-checkpoint round ended differently inside the full suite than alone.
The cause, measured: the PyTorch intra-op thread count, process-global state that several
test modules set at import (``torch.set_num_threads(1)``) and that is the number of cores
otherwise. The network's outputs differ in the last bits with it (about 1e-7; 1, 2, 3 and 4
threads all differ), the executed grasp pose inherits that, and the simulated contact
amplifies it: the first scan's TSDF is bit-identical, the second already differs in
thousands of voxels, and seeds 1 and 4 of the 3-object piles ended with other outcomes.
``GraspInference`` now runs the network with a fixed thread count (``INFERENCE_THREADS``).

The round test runs after the rest of the suite (``run_last``, see ``conftest.py``), disturbs
the known global state on top (thread count, the global random generators) and compares the
demo's round with one in a fresh process that has other settings (thread count, hash seed).
"""

import base64
import json
import os
import random
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from miscgrasp_drake import DIAGRAMS_DIR
from miscgrasp_drake.closed_loop import resolve_checkpoint, run_demo, workspace_in_world
from miscgrasp_drake.learning.checkpoint import load_network
from miscgrasp_drake.scenario import load_scenario
from miscgrasp_drake.systems.grasp_inference import INFERENCE_THREADS, GraspInference

SCENARIO = DIAGRAMS_DIR / "sim_ur5_robotiq.yaml"
REPO = Path(__file__).resolve().parents[1]

# The fresh process: the demo's round (the same call as ``miscgrasp demo``), its result as
# JSON on the last line of stdout after the printed table.
FRESH = """
import json, sys
from pathlib import Path
from miscgrasp_drake.closed_loop import run_demo
from miscgrasp_drake.scenario import load_scenario
r = run_demo(load_scenario(sys.argv[1]), Path(sys.argv[2]))
print(json.dumps({"attempts": r.attempts, "objects": r.objects, "removed": r.removed,
                  "fallen": r.fallen, "removed_objects": r.removed_objects,
                  "fallen_objects": r.fallen_objects, "stop_reason": r.stop_reason,
                  "sim_time": r.sim_time}))
"""


def _as_json(result) -> dict:
    return json.loads(json.dumps({
        "attempts": result.attempts, "objects": result.objects, "removed": result.removed,
        "fallen": result.fallen, "removed_objects": result.removed_objects,
        "fallen_objects": result.fallen_objects, "stop_reason": result.stop_reason,
        "sim_time": result.sim_time}))


def _table(stdout: str) -> list[str]:
    """The demo's printed lines, less the wall-clock time and the output path."""
    return [line for line in stdout.splitlines()
            if line and not line.startswith(("simulated ", "wrote ", "{", "INFO"))]


def _sphere_tsdf(n: int, voxel: float) -> np.ndarray:
    """A VGN-convention TSDF (0.5 at the surface, 4-voxel truncation) of a 4 cm ball on the
    table, observed everywhere."""
    c = (np.arange(n) + 0.5) * voxel
    x, y, z = np.meshgrid(c, c, c, indexing="ij")
    d = np.sqrt((x - 0.2) ** 2 + (y - 0.2) ** 2 + (z - 0.04) ** 2) - 0.04
    return np.clip(0.5 + 0.5 * d / (4 * voxel), 0.0, 1.0).astype(np.float32)


def test_inference_gives_the_same_bits_whatever_the_process_thread_count():
    scenario = load_scenario(SCENARIO)
    net = load_network(resolve_checkpoint(scenario.grasping.checkpoint), device="cpu")
    _, ws = workspace_in_world(scenario)
    inference = GraspInference(net, workspace=ws, threshold=0.0)
    tsdf = _sphere_tsdf(ws.resolution, ws.voxel_size)
    before = torch.get_num_threads()
    try:
        runs = {}
        for threads in (1, 3, 2):
            torch.set_num_threads(threads)
            runs[threads] = inference.detect(tsdf)
            assert torch.get_num_threads() == threads  # the process's setting is restored
    finally:
        torch.set_num_threads(before)
    first = runs[1]
    assert first.grasps, "the check needs detections to compare"
    for threads, d in runs.items():
        assert np.array_equal(d.quality, first.quality), threads
        assert [(g.quality, *g.position, *g.rotation.ravel(), g.width) for g in d.grasps] == \
            [(g.quality, *g.position, *g.rotation.ravel(), g.width) for g in first.grasps]
    assert INFERENCE_THREADS == 1


@pytest.mark.run_last
def test_the_demo_round_is_the_same_in_this_process_and_in_a_fresh_one(tmp_path, capsys):
    """The demo's round after the rest of the suite, with the thread count and the global
    random generators disturbed on purpose, equals the round of a fresh process."""
    env = dict(os.environ, OMP_NUM_THREADS="2", PYTHONHASHSEED="12345")
    fresh = subprocess.Popen(  # runs beside this process's round
        [sys.executable, "-c", FRESH, str(SCENARIO), str(tmp_path / "fresh")], cwd=REPO,
        env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(3)
        torch.manual_seed(1234)
        torch.rand(7)
        np.random.seed(99)
        np.random.rand(5)
        random.seed(5)
        random.random()
        here = run_demo(load_scenario(SCENARIO), tmp_path / "here")
        assert torch.get_num_threads() == 3
    finally:
        torch.set_num_threads(before)
        try:
            out, err = fresh.communicate(timeout=600)
        finally:
            fresh.kill()
    printed = capsys.readouterr().out
    assert fresh.returncode == 0, err[-3000:]
    fresh_result = json.loads(out.strip().splitlines()[-1])
    here_result = _as_json(here)
    assert here_result["attempts"], "the demo round made no attempt"
    for k, (a, b) in enumerate(zip(here_result["attempts"], fresh_result["attempts"],
                                   strict=False), 1):
        assert a == b, f"attempt {k} differs:\n here  {a}\n fresh {b}"
    assert here_result == fresh_result
    assert _table(printed) == _table(out)

    # The recording tells the same story: the table beside it, each attempt's grasp in it,
    # and a camera on the workspace instead of Meshcat's default view.
    html = (tmp_path / "here" / "demo.html").read_text()
    for line in _table(printed):
        assert line.replace("'", "&#x27;") in html, line
    commands = b"".join(base64.b64decode(b) for b in re.findall(
        r"data:application/octet-binary;base64,([A-Za-z0-9+/=]+)", html))
    assert b"set_target" in commands and b"/Cameras/default/rotated/<object>" in commands
    for k in range(1, len(here.attempts) + 1):
        assert f"miscgrasp/attempts/{k:02d}".encode() in commands, k
    assert b"miscgrasp/scans/00" in commands
