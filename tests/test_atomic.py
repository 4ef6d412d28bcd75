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
