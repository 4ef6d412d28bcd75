"""miscgrasp_drake.atomic: whole files or none, no temp files left, usual permissions."""

import os
import stat

import pytest

from miscgrasp_drake.atomic import (
    atomic_write,
    atomic_write_bytes,
    atomic_write_path,
    atomic_write_text,
)


def test_writes_whole_files_and_leaves_no_temp(tmp_path):
    p = tmp_path / "a" / "b.txt"  # missing parents are created
    assert atomic_write_text(p, "one") == p and p.read_text() == "one"
    atomic_write(p, lambda f: f.write("two"))
    assert p.read_text() == "two"
    atomic_write_bytes(p, b"\x00three")
    assert p.read_bytes() == b"\x00three"
    atomic_write_path(p, lambda tmp: tmp.write_text("four"))
    assert p.read_text() == "four"
    assert sorted(x.name for x in p.parent.iterdir()) == ["b.txt"]
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask

    def recreate_private(tmp):  # as safetensors does: a new file of mode 0o600
        tmp.unlink()
        os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600))
    atomic_write_path(p, recreate_private)
    assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask


def test_failure_keeps_the_old_file(tmp_path):
    p = tmp_path / "x.json"
    atomic_write_text(p, "old")

    def fail(f):
        f.write("partial")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        atomic_write(p, fail)
    with pytest.raises(RuntimeError):
        atomic_write_path(p, lambda tmp: fail(open(tmp, "w")))
    assert p.read_text() == "old"
    assert [x.name for x in tmp_path.iterdir()] == ["x.json"]


def test_callers_share_the_definition():
    from miscgrasp_drake import atomic
    from miscgrasp_drake.datagen import storage
    from miscgrasp_drake.learning import checkpoint

    assert storage.atomic_write is atomic.atomic_write
    assert checkpoint.atomic_write is atomic.atomic_write_path


def test_a_full_disk_names_the_file(tmp_path, monkeypatch):
    """A full disk raises ENOSPC without a file name (numpy, csv, text writers) or
    safetensors' own SafetensorError (train's checkpoint): the error names the file (issue
    36), and the CLI prints it as one line."""
    import errno

    import torch
    from safetensors import SafetensorError

    from miscgrasp_drake.cli import _one_line
    from miscgrasp_drake.learning import checkpoint
    from miscgrasp_drake.learning.config import NetConfig
    from miscgrasp_drake.learning.networks import build_network

    target = tmp_path / "rounds" / "round_00001.json"

    def full(f):
        f.write("{")
        raise OSError(errno.ENOSPC, "No space left on device")

    with pytest.raises(OSError) as info:
        atomic_write(target, full)
    assert info.value.errno == errno.ENOSPC and info.value.filename == str(target)
    assert _one_line(info.value) == f"{target}: No space left on device"
    assert list(target.parent.iterdir()) == []  # no temp file left

    def serializing(*args, **kwargs):
        raise SafetensorError('Error while serializing: IoError(Os { code: 28, kind: '
                              'StorageFull, message: "No space left on device" })')

    monkeypatch.setattr(checkpoint, "save_file", serializing)
    net = build_network(NetConfig(name="vgn", architecture="vgn"))
    with pytest.raises(OSError) as info:
        checkpoint.save_checkpoint(tmp_path / "run", net, step=1)
    weights = tmp_path / "run" / "checkpoints" / "step_00000001.safetensors"
    assert _one_line(info.value) == f"{weights}: No space left on device"

    def torch_full(*args, **kwargs):
        raise RuntimeError("[enforce fail at inline_container.cc:626] . PytorchStreamWriter "
                           "failed writing file data/0: file write failed")

    monkeypatch.setattr(torch, "save", torch_full)
    with pytest.raises(OSError, match="cannot write") as info:
        atomic_write_path(tmp_path / "state.pt", lambda p: torch.save({}, p))
    assert info.value.filename == str(tmp_path / "state.pt")
    # Errors about other files, or not about writing, pass unchanged.
    with pytest.raises(FileNotFoundError) as info:
        atomic_write(tmp_path / "x", lambda f: open(tmp_path / "missing"))
    assert info.value.filename == str(tmp_path / "missing")
    with pytest.raises(KeyError):
        atomic_write(tmp_path / "x", lambda f: {}["k"])


def test_evaluation_results_are_written_whole(tmp_path):
    """The tables and the EGAD classes write through ``atomic``: a writer that fails half
    way keeps the old file, and nothing is left beside the results."""
    import json

    from miscgrasp_drake.evaluation import tables
    from miscgrasp_drake.evaluation.clutter_removal import AttemptLog, RoundLog, round_path
    from miscgrasp_drake.evaluation.egad_classes import EgadClassConfig, write_class_table

    out = tmp_path / "results"
    rows = [{"name": "a", "x": 1}, {"name": "b", "x": 2, "y": 3}]  # y: not a column
    for path, write in ((out / "egad_classes.csv",
                         lambda: write_class_table(rows, out, EgadClassConfig(), 1.0)),
                        (out / "table.csv", lambda: tables._write_csv(out / "table.csv", rows))):
        atomic_write_text(path, "old")
        with pytest.raises(ValueError, match="fields not in fieldnames"):
            write()
        assert path.read_text() == "old"
    # A whole table run: every file in place (the plot a PNG although written under a
    # temporary name), no temporary file left.
    run = tmp_path / "runs" / "pile-pile" / "top-down"
    run.mkdir(parents=True)
    (run / "run.json").write_text(json.dumps({"planner": "top-down"}))
    attempts = [AttemptLog(k, [0.0] * 3, [0, 0, 0, 1.0], 0.05, 1.0,
                           "success" if ok else "slipped", ok, None, None, 1, 0.1, 0.2, 3)
                for k, ok in enumerate((True, False, True))]
    RoundLog("pile-pile", "top-down", 0, 0, 3, attempts, "max_failures", {"objects": []},
             wall_time=2.0).save(round_path(run, 0))
    written = tables.write_tables(tmp_path / "runs", out)
    assert (out / "benchmark_results.png").read_bytes()[:4] == b"\x89PNG"
    assert {p.name for p in out.iterdir()} == {p.name for p in written} | {
        "egad_classes.csv", "table.csv", "benchmark_runs.json"}
