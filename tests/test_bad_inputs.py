"""Bad inputs (issue 17): one line naming the input, exit code 2, no traceback, within seconds.

Each CLI case runs ``miscgrasp_drake.cli.main`` in this process (the two data-generation
hangs run as subprocesses with a time limit) and asserts the exit code, that the message
names the input, that no traceback is printed and that it ends within ``LIMIT_S``. The
matrix and its counts are in ``benchmarks/results/bad_inputs.md``.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from miscgrasp_drake import cli, errors
from miscgrasp_drake.errors import InputValueError, RunLock, UserError

REPO = Path(__file__).resolve().parents[1]
HARDWARE_SCENARIO = REPO / "diagrams" / "hardware_ur5_robotiq.yaml"
VGN_CHECKPOINT = REPO / "models" / "checkpoints" / "vgn_40.safetensors"
LIMIT_S = 10.0  # each in-process case (most take well under a second)
HANG_LIMIT_S = 90.0  # each subprocess case (3–5 s of start-up on 2 busy cores)
MEMORY = 16 * 2**30  # the memory check sees this much, whatever the machine has


def _cube_obj(size: float, nan: bool = False) -> str:
    v = [(x, y, z) for x in (0, size) for y in (0, size) for z in (0, size)]
    lines = [f"v {a} {b} {c}" for a, b, c in v]
    if nan:
        lines[7] = "v nan 0.05 0.05"
    quads = [(1, 3, 4, 2), (5, 6, 8, 7), (1, 2, 6, 5), (3, 7, 8, 4), (1, 5, 7, 3), (2, 4, 8, 6)]
    return "\n".join(lines + ["f " + " ".join(map(str, q)) for q in quads]) + "\n"


def _alias_bomb() -> str:
    """Nine levels of nine aliases under one unknown key: 9⁹ leaves once expanded."""
    lines = ["bogus:", "  a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    lines += [f"  a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]" for i in range(1, 9)]
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def f(tmp_path_factory) -> dict[str, str]:
    """Every bad input file, by name (format keys of the CASES' arguments)."""
    root = tmp_path_factory.mktemp("bad_inputs")
    p = {"tmp": root}

    def write(name: str, text: str) -> None:
        path = root / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        p[name.replace("/", "_").replace(".", "_")] = path

    (root / "adir").mkdir()
    (root / "empty_objects").mkdir()
    write("afile", "not a folder\n")
    write("bomb.yaml", _alias_bomb())
    write("size_big.yaml", "workspace:\n  size: big\n")
    write("size_neg.yaml", "workspace:\n  size: -0.4\n")
    write("empty.yaml", "")
    write("list.yaml", "- a\n- b\n")
    write("lr_fast.yaml", "lr_max: fast\n")
    write("lr_sci.yaml", "lr_max: 4e-4\n")
    write("settle_fast.yaml", "settle_time: fast\n")
    write("min_objects.yaml", "min_objects: 0\n")
    write("unknown_key.yaml", "lr_max: 0.1\n")
    write("not_yaml.yaml", "a: [1, 2\n")
    write("nan/cube.obj", _cube_obj(0.05, nan=True))
    write("big/cube.obj", _cube_obj(10000.0))
    write("ycb/002_can/google_16k/textured.obj", _cube_obj(0.05))
    write("ycb/002_can/tsdf/textured.obj", _cube_obj(0.06))
    write("ycb/003_box/poisson/textured.obj", _cube_obj(0.04))
    for i in range(3):
        write(f"rejected/m{i}.obj", "no vertices here\n")
    write("huge.yaml", "bogus: 1\n" + ("#" * 99 + "\n") * 125_000)  # 12.5 MB
    write("long_unknown.yaml", "".join(f"k{i}: [1, 2, 3, 4, 5, 6, 7, 8]\n" for i in range(3000)))
    write("dup/cube.obj", _cube_obj(0.05))
    write("many/cube.obj", _cube_obj(0.05))
    write("dup/cube.stl", "solid cube\nendsolid cube\n")
    write("junk/notes.txt", "someone else's folder\n")
    for name in ("some_data", "empty_runs"):
        (root / name).mkdir()
    for name in ("adir", "empty_objects", "some_data", "empty_runs", "junk", "dup"):
        p[name] = root / name
    shutil.copytree(REPO / "datasets" / "train_pile", root / "train_pile")  # a compact set
    # Checkpoint headers no network runs on, and a checkpoint renamed .pt.
    from safetensors import safe_open

    from miscgrasp_drake.learning.checkpoint import write_header_entry

    with safe_open(str(VGN_CHECKPOINT), framework="pt") as ck:
        net_config = json.loads(ck.metadata()["net_config"])
    for name, change in (("ck_res4000", {"resolution": 4000}),
                         ("ck_negative_size", {"workspace_size": -0.4})):
        shutil.copy(VGN_CHECKPOINT, root / f"{name}.safetensors")
        write_header_entry(root / f"{name}.safetensors", "net_config", {**net_config, **change})
        p[name] = root / f"{name}.safetensors"
    shutil.copy(VGN_CHECKPOINT, root / "vgn_40.pt")
    p["ck_pt"] = root / "vgn_40.pt"
    p["vgn"] = VGN_CHECKPOINT
    # A dataset whose first scene file was cut short (a full disk, a killed copy).
    from miscgrasp_drake.learning.synthetic import write_box_dataset

    cut = write_box_dataset(root / "cut_data", n_scenes=2, resolution=24)
    first = sorted((Path(cut) / "scenes").glob("*.npz"))[0]
    first.write_bytes(first.read_bytes()[:300])
    p["cut_data"], p["cut_npz"] = Path(cut), first
    p["compact"] = root / "train_pile"
    return {k: str(v) for k, v in p.items()}


@pytest.fixture(scope="module", autouse=True)
def _parser_imported():
    cli.build_parser()  # pay the imports once, not inside the first case's time


@pytest.fixture(autouse=True)
def _fixed_memory(monkeypatch):
    monkeypatch.setattr(errors, "available_memory", lambda: MEMORY)
    monkeypatch.delenv(errors.DEBUG_ENV, raising=False)


class _Hang(Exception):
    pass


def run_cli(argv: list[str], capsys, limit_s: float = LIMIT_S) -> tuple[int, str, str, float]:
    """(exit code, stdout, stderr, seconds) of ``miscgrasp ARGV``; a run past 3 × ``limit_s``
    is stopped by SIGALRM so that a hang fails instead of blocking the suite."""

    def alarm(*_):
        raise _Hang(f"{argv} still running after {3 * limit_s:.0f} s")

    old = signal.signal(signal.SIGALRM, alarm)
    signal.alarm(int(3 * limit_s))
    t = time.perf_counter()
    try:
        rc = cli.main(argv)
    except SystemExit as e:  # argparse's refusals
        rc = e.code
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    dt = time.perf_counter() - t
    out, err = capsys.readouterr()
    return rc, out, err, dt


def assert_one_line(rc, out, err, dt, *, expect_rc=2, needle: str | list[str]):
    needles = [needle] if isinstance(needle, str) else needle
    assert "Traceback" not in out + err, err
    assert rc == expect_rc, (rc, out, err)
    text = err if expect_rc == 2 else out
    lines = [ln for ln in text.splitlines()
             if ln.startswith(("miscgrasp", "  rejected", "  repaired"))]
    assert len(lines) == 1 or expect_rc != 2, lines
    assert all(n in lines[0] for n in needles), (needles, lines)
    assert dt < LIMIT_S, f"took {dt:.1f} s"


# (class, id, argv with {file} keys, expected exit code, text the message must hold)
CASES = [
    # -- hangs ------------------------------------------------------------------------------
    ("hang", "scenario-alias-bomb", "demo --scenario {bomb_yaml}", 2,
     ["bomb.yaml", "unknown field 'bogus'"]),
    ("hang", "evaluate-count-999", "evaluate --scene pile --objects procedural --count 999 "
     "--planner top-down --rounds 1 --workers 1 --out {tmp}/ev999", 2,
     ["round 0: no valid scene", "999 objects fill", "a 0.4 m workspace holds", "ask for fewer"]),
    ("hang", "evaluate-count-2000", "evaluate --scene pile --objects procedural --count 2000 "
     "--planner top-down --rounds 1 --workers 1 --out {tmp}/ev2000", 2,
     ["object set 'procedural': 2000 objects even of its smallest", "ask for fewer"]),
    ("hang", "scenario-12-mb", "demo --scenario {huge_yaml}", 2,
     ["huge.yaml", "11.9 MiB, more than the 1 MiB a scenario may hold"]),
    ("hang", "scenario-unknown-key-100-kb", "demo --scenario {long_unknown_yaml}", 2,
     ["long_unknown.yaml", "unknown field 'k0' at k0"]),
    ("hang", "demo-meshcat-host-unresolvable",
     "demo --meshcat-host no-such-host.invalid --objects 1 --out {tmp}/dm", 2,
     ["Meshcat host 'no-such-host.invalid' (--meshcat-host", "resolve"]),
    ("hang", "objects-import-vertex-limit",
     "objects import {tmp}/many --max-vertices 4 --cache-dir {tmp}/cache", 1,
     ["many/cube.obj", "8 vertices, more than the limit of 4", "--max-vertices"]),
    ("hang", "generate-resolution-1000", "generate-data {tmp}/o --resolution 1000", 2,
     ["--resolution 1000 needs", "GiB"]),
    ("hang", "train-resolution-1000", "train --model vgn --data {some_data} --resolution 1000",
     2, ["--resolution", "GiB"]),
    # -- out-of-range values ---------------------------------------------------------------
    ("range", "generate-scenes-0", "generate-data {tmp}/o --scenes 0", 2, "--scenes"),
    ("range", "generate-scenes-neg", "generate-data {tmp}/o --scenes -3", 2, "--scenes"),
    ("range", "generate-workers-0", "generate-data {tmp}/o --workers 0", 2, "--workers"),
    ("range", "generate-workers-neg", "generate-data {tmp}/o --workers -1", 2, "--workers"),
    ("range", "generate-resolution-7", "generate-data {tmp}/o --resolution 7", 2,
     ["--resolution", "multiple of 8"]),
    ("range", "generate-config-min-objects", "generate-data {tmp}/o --config {min_objects_yaml}",
     2, ["min_objects.yaml", "min_objects"]),
    ("range", "evaluate-rounds-0", "evaluate --planner top-down --rounds 0", 2, "--rounds"),
    ("range", "evaluate-rounds-neg", "evaluate --planner top-down --rounds -2", 2, "--rounds"),
    ("range", "evaluate-resolution-1",
     "evaluate --scene pile --objects procedural --planner top-down --resolution 1 --out "
     "{tmp}/evres", 2, ["--resolution", "multiple of 8", "got 1 (try 8)"]),
    ("range", "evaluate-resolution-7",
     "evaluate --scene pile --objects procedural --planner top-down --resolution 7 --out "
     "{tmp}/evres", 2, ["--resolution", "multiple of 8", "got 7 (try 8)"]),
    ("range", "evaluate-threshold-high", "evaluate --planner top-down --threshold 1.5", 2,
     "--threshold"),
    ("range", "evaluate-threshold-neg", "evaluate --planner top-down --threshold -0.5", 2,
     "--threshold"),
    ("range", "evaluate-workers-0", "evaluate --planner top-down --workers 0", 2, "--workers"),
    ("range", "evaluate-workers-neg", "evaluate --planner top-down --workers -1", 2,
     "--workers"),
    ("range", "evaluate-count-0", "evaluate --scene pile --objects procedural --count 0", 2,
     "--count"),
    ("range", "egad-classes-points-0", "egad-classes --points 0", 2, "--points"),
    ("range", "demo-objects-0", "demo --objects 0", 2, "--objects"),
    ("range", "train-steps-0", "train --model vgn --data {some_data} --steps 0", 2, "--steps"),
    ("range", "train-epochs-0", "train --model vgn --data {some_data} --epochs 0", 2,
     "--epochs"),
    ("range", "train-stop-past-steps",
     "train --model vgn --data {some_data} --steps 5 --stop-at 6", 2, ["--stop-at", "past"]),
    ("range", "scenario-force-limit", ["demo", "--scenario-text", "grasping: {{protocol: {{force_limit: 1.0e5}}}}"],
     2, ["scenario_text", "grasping.protocol.force_limit", "clamp"]),
    ("range", "evaluate-table-lift-alone",
     "evaluate --checkpoint {vgn} --detection paper --table-lift --out {tmp}/tl", 2,
     ["--table-lift", "table_clearance"]),
    ("range", "scenario-detection-turns", ["demo", "--scenario-text",
                                           "grasping: {{detection: {{turns: 3}}}}"],
     2, ["scenario_text", "grasping.detection.turns", "1, 2 or 4"]),
    ("range", "scenario-async-worker", ["demo", "--scenario-text",
                                        "grasping: {{asynchronous: {{worker: fork}}}}"],
     2, ["grasping.asynchronous.worker", "'thread' or 'process'"]),
    ("range", "scenario-threshold", ["demo", "--scenario-text",
                                     "grasping: {{quality_threshold: 1.5}}"],
     2, "grasping.quality_threshold"),
    ("range", "scenario-turn-threads", ["demo", "--scenario-text",
                                        "grasping: {{turn_threads: 0}}"],
     2, "grasping.turn_threads"),
    ("range", "scenario-runtime", ["demo", "--scenario-text", "grasping: {{runtime: onnx}}"],
     2, ["grasping.runtime", "torch, openvino"]),
    ("range", "evaluate-runtime", "evaluate --checkpoint {vgn} --runtime tensorrt", 2,
     ["--runtime", "openvino"]),
    ("range", "scenario-resolution-vs-checkpoint",
     ["demo", "--objects", "1", "--out", "{tmp}/demo", "--scenario-text",
      "workspace: {{resolution: 32}}"], 2, ["workspace.resolution 32", "40"]),
    ("range", "tables-runs-missing", "benchmark-tables --runs {tmp}/missing --out {tmp}/t", 2,
     ["--runs", "not found"]),
    ("range", "tables-runs-empty", "benchmark-tables --runs {empty_runs} --out {tmp}/t", 2,
     ["--runs", "no `evaluate` runs"]),
    # -- tracebacks for users' mistakes ---------------------------------------------------
    ("traceback", "train-data-missing", "train --model vgn --data {tmp}/nodata", 2,
     ["--data", "nodata"]),
    ("traceback", "train-data-absent", "train --model vgn", 2, "--data"),
    ("traceback", "train-init-weights-missing",
     "train --model vgn --data {some_data} --init-weights {tmp}/nock", 2, "--init-weights"),
    ("traceback", "evaluate-checkpoint-missing", "evaluate --checkpoint {tmp}/nock", 2,
     "nock"),
    ("traceback", "evaluate-objects-missing",
     "evaluate --scene pile --objects {tmp}/noobj --planner top-down --rounds 1 --out {tmp}/ev",
     2, "noobj"),
    ("traceback", "demo-objects-set-missing", "demo --objects-set {tmp}/noobj --out {tmp}/d",
     2, "noobj"),
    ("traceback", "generate-config-dir", "generate-data {tmp}/o --config {adir}", 2,
     ["--config", "directory"]),
    ("traceback", "train-config-dir", "train --model vgn --data {some_data} --config {adir}", 2,
     ["--config", "directory"]),
    ("traceback", "demo-scenario-dir", "demo --scenario {adir}", 2, ["adir", "directory"]),
    ("traceback", "generate-out-file", "generate-data {afile}", 2,
     ["OUT", "afile", "not a folder"]),
    ("traceback", "train-out-file", "train --model vgn --data {some_data} --out {afile}", 2,
     ["--out", "not a folder"]),
    ("traceback", "demo-out-file", "demo --out {afile}", 2, ["--out", "not a folder"]),
    ("traceback", "train-lr-not-a-number",
     "train --model vgn --data {some_data} --config {lr_fast_yaml}", 2,
     ["lr_fast.yaml", "lr_max must be a number"]),
    ("traceback", "train-lr-yaml-exponent",
     "train --model vgn --data {some_data} --config {lr_sci_yaml}", 2, ["lr_max", "4.0e-4"]),
    ("traceback", "generate-config-type", "generate-data {tmp}/o --config {settle_fast_yaml}", 2,
     ["settle_fast.yaml", "settle_time must be a number"]),
    ("traceback", "generate-config-unknown-key",
     "generate-data {tmp}/o --config {unknown_key_yaml}", 2, ["unknown_key.yaml", "lr_max"]),
    ("traceback", "generate-config-not-yaml", "generate-data {tmp}/o --config {not_yaml_yaml}",
     2, ["not_yaml.yaml", "not YAML"]),
    ("traceback", "scenario-size-big", "demo --scenario {size_big_yaml}", 2,
     ["size_big.yaml", "workspace.size", "big"]),
    ("traceback", "scenario-size-negative", "demo --scenario {size_neg_yaml}", 2,
     ["size_neg.yaml", "workspace.size must be > 0"]),
    ("traceback", "scenario-empty-file", "demo --scenario {empty_yaml}", 2,
     ["empty.yaml", "empty"]),
    ("traceback", "scenario-not-a-mapping", "demo --scenario {list_yaml}", 2,
     ["list.yaml", "mapping"]),
    # -- folders never mixed (issue 36) ----------------------------------------------------
    ("mixed", "rebuild-into-a-foreign-folder", "dataset rebuild {compact} {junk}", 2,
     ["junk is not empty (notes.txt)", "same dataset"]),
    ("mixed", "generate-into-a-foreign-folder", "generate-data {junk} --no-progress", 2,
     ["junk is not empty (notes.txt)", "generate-data writes only"]),
    ("mixed", "merge-into-a-foreign-folder", "dataset merge {junk} {compact}", 2,
     ["junk is not empty (notes.txt)", "dataset merge writes only"]),
    ("mixed", "generate-into-a-compact-set", "generate-data {compact} --no-progress", 2,
     ["train_pile holds a compact dataset"]),
    ("mixed", "objects-duplicate-name", "objects import {dup} --cache-dir {tmp}/cache", 2,
     ["dup/cube.obj", "dup/cube.stl", "object named 'cube'"]),
    # -- tracebacks and silent results of issue 36 ------------------------------------------
    ("traceback", "checkpoint-resolution-4000",
     "evaluate --checkpoint {ck_res4000} --rounds 1 --out {tmp}/ev", 2,
     ["ck_res4000.safetensors", "net_config.resolution 4000 needs", "GiB"]),
    ("traceback", "checkpoint-negative-workspace",
     "evaluate --checkpoint {ck_negative_size} --rounds 1 --out {tmp}/ev", 2,
     ["ck_negative_size.safetensors", "net_config.workspace_size must be > 0"]),
    ("traceback", "export-truncated-scene", "dataset export {cut_data} {tmp}/cut_compact", 2,
     ["{cut_npz}", "not a readable scene file"]),
    ("silent", "scenario-random-seed", ["demo", "--scenario-text", "random_seed: 3"], 2,
     ["scenario_text: random_seed: nothing reads it", "--seed"]),
    ("silent", "scenario-unknown-camera-under-wrist-scan",
     ["demo", "--scenario-text", "grasping: {{cameras: [scene_camera, nope]}}"], 2,
     ["grasping.cameras: unknown camera(s) ['nope']"]),
    ("silent", "scenario-unknown-wrist-camera",
     ["demo", "--scenario-text", "grasping: {{wrist_scan: {{camera: nope}}}}"], 2,
     ["grasping.wrist_scan.camera: unknown camera 'nope'"]),
    ("silent", "checkpoint-renamed-pt", "evaluate --checkpoint {ck_pt} --rounds 1 --out {tmp}/ev",
     2, ["vgn_40.pt", "a safetensors checkpoint named .pt", "name it *.safetensors"]),
    # -- silent changes to geometry (objects import reports each rejected file; exit 1) -----
    ("geometry", "mesh-nan-vertex", "objects import {tmp}/nan --cache-dir {tmp}/cache", 1,
     ["nan/cube.obj", "NaN/inf", "--accept-repairs"]),
    ("geometry", "mesh-10-km", "objects import {tmp}/big --cache-dir {tmp}/cache", 1,
     ["big/cube.obj", "largest extent", "--units"]),
    ("geometry", "demo-objects-set-nan",
     "demo --objects 1 --objects-set {tmp}/nan --out {tmp}/d", 2,
     ["cube.obj", "NaN/inf"]),
]


def _argv(spec, f) -> list[str]:
    parts = spec.split() if isinstance(spec, str) else spec
    return [p.format(**f) for p in parts]


@pytest.mark.parametrize(("group", "argv", "expect_rc", "needle"),
                         [pytest.param(g, a, rc, n, id=f"{g}-{i}") for g, i, a, rc, n in CASES])
def test_bad_input(group, argv, expect_rc, needle, f, capsys):
    rc, out, err, dt = run_cli(_argv(argv, f), capsys)
    needles = [needle] if isinstance(needle, str) else needle
    assert_one_line(rc, out, err, dt, expect_rc=expect_rc,
                    needle=[n.format(**f) if "{" in n else n for n in needles])


def test_device_cuda_without_cuda(f, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    for argv in (f"train --model vgn --data {f['some_data']} --device cuda",
                 f"evaluate --checkpoint {VGN_CHECKPOINT} --device cuda --out {f['tmp']}/ev"):
        rc, out, err, dt = run_cli(argv.split(), capsys)
        assert_one_line(rc, out, err, dt, needle=["--device cuda", "CUDA is not available"])
    rc, out, err, dt = run_cli(["demo", "--objects", "1", "--out", f"{f['tmp']}/d",
                                "--scenario-text", "grasping: {device: cuda}"], capsys)
    assert_one_line(rc, out, err, dt, needle=["grasping.device cuda", "CUDA is not available"])


def test_hardware_scenario_without_its_packages(f, capsys):
    try:
        import rtde_control  # noqa: F401

        pytest.skip("ur-rtde is installed")
    except ImportError:
        pass
    rc, out, err, dt = run_cli(["diagram", str(HARDWARE_SCENARIO), "--out",
                                f"{f['tmp']}/hw.dot"], capsys)
    assert_one_line(rc, out, err, dt, needle=["!Ur5RtdeDriver", "pip install"])


def test_ray_backends_without_ray(f, capsys):
    try:
        import ray  # noqa: F401

        pytest.skip("ray is installed")
    except ImportError:
        pass
    rc, out, err, dt = run_cli(["evaluate", "--scene", "pile", "--objects", "procedural",
                                "--planner", "top-down", "--rounds", "2", "--workers", "2",
                                "--backend", "ray", "--out", f"{f['tmp']}/ray"], capsys)
    assert_one_line(rc, out, err, dt, needle=["--backend ray", "pip install ray"])
    rc, out, err, dt = run_cli(["generate-data", f"{f['tmp']}/ray-data", "--ray-address",
                                "local", "--no-progress"], capsys)
    assert_one_line(rc, out, err, dt, needle=["'ray'", "not installed"])


def test_evaluate_resumed_with_another_count(f, capsys, monkeypatch):
    from miscgrasp_drake.evaluation import clutter_removal
    from miscgrasp_drake.evaluation.experiments import custom_experiment
    from miscgrasp_drake.planning import TopDownPlanner
    from miscgrasp_drake.seeds import TEST_SEED

    base = (f"evaluate --scene pile --objects {f['empty_objects']} --planner top-down "
            f"--rounds 1 --workers 1 --out {f['tmp']}/resume").split()
    rc, out, err, dt = run_cli([*base, "--count", "1"], capsys)
    assert_one_line(rc, out, err, dt, needle=["empty_objects", "no .urdf or mesh"])
    run = Path(f["tmp"]) / "resume" / "pile-empty_objects" / "top-down"
    assert not (run / "run.json").exists()  # a run that fails before its first round
    # A run of that folder with one round done (the round itself stubbed: it takes 10 s).
    with monkeypatch.context() as m:
        def one_round(planner, experiment, out, *args):
            (out / "rounds").mkdir(parents=True, exist_ok=True)
            (out / "rounds" / "round_00000.json").write_text("{}")
            return []

        m.setattr(clutter_removal, "_run_rounds", one_round)
        exp = custom_experiment("pile", f["empty_objects"], count=1, rounds=1)
        clutter_removal.run_experiment(TopDownPlanner(resolution=40), exp, run, seed=TEST_SEED,
                                       rounds=1)
    rc, out, err, dt = run_cli([*base, "--count", "2"], capsys)
    assert_one_line(rc, out, err, dt, needle=["holds a run", "object_count 1 → 2"])


def test_train_on_a_truncated_scene_file(f, capsys):
    """BadZipFile was a traceback; it is one line naming the file (training builds its
    network before it reads a scene: 15 s here, so a longer limit than the table's)."""
    argv = (f"train --model vgn --data {f['cut_data']} --resolution 24 --steps 1 --out "
            f"{f['tmp']}/cut_run").split()
    rc, out, err, dt = run_cli(argv, capsys, limit_s=HANG_LIMIT_S)
    assert dt < HANG_LIMIT_S
    assert_one_line(rc, out, err, 0.0, needle=[f["cut_npz"], "not a readable scene file"])


def test_a_refused_evaluate_leaves_no_run_json(f, capsys):
    """evaluate --resolution 1 was a traceback that left a run.json (issue 36)."""
    run_cli(f"evaluate --scene pile --objects procedural --planner top-down --resolution 1 "
            f"--out {f['tmp']}/evres1".split(), capsys)
    assert not list(Path(f["tmp"]).glob("evres1/**/run.json"))


def test_debug_shows_the_traceback(f, monkeypatch):
    argv = ["generate-data", f"{f['tmp']}/o", "--scenes", "0"]
    with pytest.raises(InputValueError, match="--scenes"):
        cli.main([*argv, "--debug"])
    monkeypatch.setenv(errors.DEBUG_ENV, "1")
    with pytest.raises(UserError, match="--scenes"):
        cli.main(argv)


# -- the hangs that ran until the disk filled: subprocesses with a time limit ---------------


def _miscgrasp(*args: str) -> tuple[int, str, float]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "miscgrasp_drake.cli", *args], env=env,
                       capture_output=True, text=True, timeout=HANG_LIMIT_S, cwd=REPO)
    return p.returncode, p.stdout + p.stderr, time.perf_counter() - t


@pytest.mark.parametrize(("sets", "needle"), [
    pytest.param("nosuchset", "--object-sets: nosuchset: neither a known object set",
                 id="hang-unknown-set"),
    pytest.param("{rejected}", "stopped after 20 scenes in a row failed",
                 id="hang-every-mesh-rejected"),
])
def test_generate_data_stops(sets, needle, f):
    out = Path(f["tmp"]) / f"gen-{abs(hash(sets))}"
    sets = sets.format(rejected=str(Path(f["tmp"]) / "rejected"))
    rc, text, dt = _miscgrasp("generate-data", str(out), "--scene-type", "pile", "--scenes",
                              "1", "--object-sets", sets, "--no-progress")
    assert "Traceback" not in text, text
    assert rc == 2, text
    assert [ln for ln in text.splitlines() if ln.startswith("miscgrasp ") and needle in ln]
    assert dt < HANG_LIMIT_S
    assert len(list(out.glob("skipped/*.json"))) == 0  # nothing left to skip on a rerun


# -- geometry: what a flag accepts, and the layout of one object per folder -----------------


def test_accepted_repair_is_named(f):
    from miscgrasp_drake.objects.assets import import_object

    root = Path(f["tmp"]) / "nan_urdf"
    root.mkdir()
    (root / "cube.obj").write_text(_cube_obj(0.05, nan=True))
    (root / "cube.urdf").write_text(
        '<robot name="cube"><link name="base"><visual><geometry><mesh filename="cube.obj"/>'
        '</geometry></visual><collision><geometry><box size="0.05 0.05 0.05"/></geometry>'
        "</collision></link></robot>")
    with pytest.raises(UserError, match="NaN/inf"):
        import_object(root / "cube.urdf", cache_dir=root / "cache")
    asset = import_object(root / "cube.urdf", cache_dir=root / "cache", accept_repairs=True)
    assert asset.repairs and "dropped 1 of 8 vertices" in asset.repairs[0]


def test_one_object_per_subfolder(f, capsys):
    rc, out, err, dt = run_cli(["objects", "import", f"{f['tmp']}/ycb", "--cache-dir",
                                f"{f['tmp']}/cache"], capsys)
    assert rc == 0 and "ycb: 2 imported, 0 rejected" in out, (out, err)
    from miscgrasp_drake.objects.registry import load_object_set

    entries = list(load_object_set(Path(f["tmp"]) / "ycb"))
    assert [e.name for e in entries] == ["002_can", "003_box"]
    assert entries[0].source_path.parent.name == "google_16k"  # the shallowest .obj, by path


def test_integer_depth_is_refused():
    from miscgrasp_drake.perception.rigs import CameraIntrinsics
    from miscgrasp_drake.perception.tsdf import sanitize_depth

    k = CameraIntrinsics.d435()
    with pytest.raises(InputValueError, match="dtype uint16"):
        sanitize_depth(np.full((k.height, k.width), 500, np.uint16), k)


# -- also: Meshcat on the loopback, one live training run per folder -------------------------


def _listening_addresses(port: int) -> set[str]:
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            rows = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for row in rows:
            local, state = row.split()[1], row.split()[3]
            addr, p = local.rsplit(":", 1)
            if state == "0A" and int(p, 16) == port:  # LISTEN
                found.add(addr)
    return found


def test_meshcat_listens_on_loopback_only(monkeypatch):
    from miscgrasp_drake.viz.meshcat_systems import MESHCAT_HOST_ENV, make_meshcat

    monkeypatch.delenv(MESHCAT_HOST_ENV, raising=False)
    meshcat = make_meshcat()
    addresses = _listening_addresses(meshcat.port())
    if not addresses:
        pytest.skip("no /proc/net/tcp here")
    loopback = {"0100007F", "00000000000000000000000001000000"}
    assert addresses <= loopback, addresses  # never 0.0.0.0 or ::


def test_a_meshcat_host_that_does_not_resolve_is_one_line(monkeypatch):
    """A name the resolver never answers blocked Drake's Meshcat with no port open; it is
    refused after RESOLVE_TIMEOUT_S, a name it refuses at once (issue 36)."""
    import socket

    from miscgrasp_drake.viz import meshcat_systems as ms

    def never(*args, **kwargs):
        time.sleep(30)

    monkeypatch.setattr(socket, "getaddrinfo", never)
    monkeypatch.setattr(ms, "RESOLVE_TIMEOUT_S", 0.5)
    monkeypatch.setenv(ms.MESHCAT_HOST_ENV, "meshcat.example")
    t = time.perf_counter()
    with pytest.raises(UserError, match=r"'meshcat.example' \(--meshcat-host.*did not resolve "
                                        r"within 0.5 s"):
        ms.make_meshcat()
    assert time.perf_counter() - t < 2.0

    def unknown(*args, **kwargs):
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", unknown)
    with pytest.raises(UserError, match="not a host name this machine resolves"):
        ms.make_meshcat()


def test_a_folder_held_by_a_live_run_is_refused(f, capsys):
    run = Path(f["tmp"]) / "run"
    with RunLock(run):
        rc, out, err, dt = run_cli(["train", "--model", "vgn", "--data", f["some_data"],
                                    "--out", str(run), "--steps", "1"], capsys)
    assert_one_line(rc, out, err, dt, needle=["--out", "another live run", f"pid {os.getpid()}"])
    # a run killed with -9 leaves no stale lock
    code = (f"from miscgrasp_drake.errors import RunLock; import time; "
            f"RunLock({str(run)!r}); print('held', flush=True); time.sleep(60)")
    p = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True,
                         cwd=REPO)
    try:
        assert p.stdout.readline().strip() == "held"
        with pytest.raises(UserError, match="another live run"):
            RunLock(run)
        p.kill()
        p.wait(10)
    finally:
        if p.poll() is None:
            p.kill()
    RunLock(run).release()


# -- valid inputs are unchanged -----------------------------------------------------------


def test_valid_inputs_still_pass():
    from miscgrasp_drake.datagen.config import DataGenConfig
    from miscgrasp_drake.scenario import load_scenario

    for scenario in (REPO / "diagrams").glob("*.yaml"):
        load_scenario(scenario)
    DataGenConfig()
    for path in (REPO / "models" / "datagen").glob("*.yaml"):
        DataGenConfig.from_dict({**DataGenConfig().to_dict(), **yaml.safe_load(path.read_text())})
    for meta in (REPO / "data").glob("*/metadata.yaml"):
        DataGenConfig.from_dict(yaml.safe_load(meta.read_text())["config"])
