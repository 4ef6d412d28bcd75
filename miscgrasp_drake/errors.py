"""Inputs a user can fix, and the boundary checks that refuse them.

``UserError`` is the one exception for a bad flag, config field, file or environment: its
message names the input and says what is wrong. The ``miscgrasp`` command prints it as one
line and exits 2; the traceback is shown only with ``--debug`` or ``MISCGRASP_DEBUG=1``.
Library errors that are about user input (``ScenarioError``, ``ObjectImportError``,
``CheckpointError``, ``DatasetError`` ...) derive from it, next to their builtin base.

The checks here are called where inputs enter: argparse ``type=`` functions, the config
dataclasses' ``__post_init__`` and scenario loading. None of them allocates anything.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import math
import os
from pathlib import Path
from typing import Any

DEBUG_ENV = "MISCGRASP_DEBUG"

#: Bytes per voxel assumed when checking that a grid fits in memory: Open3D's uniform TSDF
#: voxel (tsdf and weight floats, a double RGB colour) is 32 B, before any copy of the grid.
TSDF_BYTES_PER_VOXEL = 32


class UserError(Exception):
    """An input the user can fix; the message names the input and what is wrong with it."""


class InputValueError(UserError, ValueError):
    """A value out of range or of the wrong type. ``field`` names the config field, if any."""

    def __init__(self, message: str, *, field: str | None = None):
        super().__init__(message)
        self.field = field

    def __reduce__(self):
        # Pickled whole: an error raised in a worker process reaches the parent intact.
        return _input_value_error, (str(self), self.field)

    def named(self, flag: str) -> InputValueError:
        """The same error, naming the flag (or file) the value came from:
        ``num_scenes must be ≥ 1`` → ``--scenes (num_scenes) must be ≥ 1``."""
        text, field = str(self), self.field or ""
        if flag.endswith(":"):  # a file: "--config x.yaml: lr_max must be …"
            return InputValueError(f"{flag} {text}", field=self.field)
        if field and text.startswith(field) and text[len(field):len(field) + 1] in " [:":
            same = flag.lstrip("-").replace("-", "_") == field
            text = f"{flag}{'' if same else f' ({field})'}{text[len(field):]}"
        else:
            text = f"{flag}: {text}"
        return InputValueError(text, field=self.field)


class MissingDependencyError(UserError, ImportError):
    """An optional package that this input (a driver, a backend) needs is not installed."""


# ------------------------------------------------------------------------------ values


def _fmt(x: Any) -> str:
    return repr(x) if isinstance(x, str) else f"{x}"


def check_range(name: str, value: Any, *, lo: float | None = None, hi: float | None = None,
                lo_open: bool = False, hi_open: bool = False, integer: bool = False,
                field: str | None = None) -> Any:
    """``value`` if it is a finite number (an ``int`` when ``integer``) in the given bounds.

    Raises:
        InputValueError: naming ``name`` and the bounds.
    """
    kind = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, int | float) or (
            integer and not isinstance(value, int)):
        raise InputValueError(f"{name} must be {kind}, got {_fmt(value)}", field=field)
    if not math.isfinite(value):
        raise InputValueError(f"{name} must be finite, got {value}", field=field)
    if lo is not None and (value <= lo if lo_open else value < lo):
        raise InputValueError(f"{name} must be {'>' if lo_open else '≥'} {lo}, got {value}",
                              field=field)
    if hi is not None and (value >= hi if hi_open else value > hi):
        raise InputValueError(f"{name} must be {'<' if hi_open else '≤'} {hi}, got {value}",
                              field=field)
    return value


def check_choice(name: str, value: Any, choices, *, field: str | None = None) -> Any:
    if value not in choices:
        raise InputValueError(f"{name} must be one of {', '.join(map(str, choices))}, got "
                              f"{_fmt(value)}", field=field)
    return value


def available_memory() -> int:
    """Bytes this process may still allocate: MemAvailable, capped by a cgroup limit."""
    avail = None
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                avail = int(line.split()[1]) * 1024
                break
    except OSError:
        pass
    if avail is None:
        try:
            avail = os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        except (ValueError, OSError, AttributeError):
            avail = 1 << 62  # unknown: do not refuse
    for limit_file, usage_file in (("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory.current"),):
        try:
            limit = Path(limit_file).read_text().strip()
            if limit != "max":
                avail = min(avail, int(limit) - int(Path(usage_file).read_text()))
        except (OSError, ValueError):
            pass
    return avail


def check_grid(name: str, resolution: Any, *, grids: int = 1,
               bytes_per_voxel: int = TSDF_BYTES_PER_VOXEL, multiple_of: int | None = None,
               field: str | None = None, others: int = 0) -> int:
    """``resolution`` if it is a positive integer (a multiple of ``multiple_of``) whose
    ``grids`` grids of ``resolution³`` voxels (plus ``others`` bytes) fit in the memory
    available now; checked before anything is allocated.

    Raises:
        InputValueError: naming ``name`` and, for memory, the bytes needed and available.
    """
    check_range(name, resolution, lo=1, integer=True, field=field)
    if multiple_of and resolution % multiple_of:
        below = resolution - resolution % multiple_of
        near = " or ".join(str(n) for n in (below, below + multiple_of) if n > 0)
        raise InputValueError(
            f"{name} must be a multiple of {multiple_of} (the networks' three stride-2 "
            f"levels), got {resolution} (try {near})", field=field)
    need = grids * resolution**3 * bytes_per_voxel + others
    avail = available_memory()
    if need > avail:
        raise InputValueError(
            f"{name} {resolution} needs {grids if grids > 1 else 'a'} {resolution}³ grid"
            f"{'s' if grids > 1 else ''} of {bytes_per_voxel} B per voxel: "
            f"{_gib(need)} GiB, more than the {_gib(avail)} GiB of memory available",
            field=field)
    return resolution


def _gib(n: int) -> str:
    return f"{n / 2**30:.1f}"


def check_device(name: str, device: str) -> str:
    """``device`` ("auto", "cpu", "cuda", "cuda:N", ...) if this machine has it."""
    if device == "auto":
        return device
    import torch

    try:
        d = torch.device(device)
    except (RuntimeError, TypeError) as e:
        raise InputValueError(f"{name} {device!r} is not a device ({e})", field=name) from e
    if d.type == "cuda":
        if not torch.cuda.is_available():
            raise InputValueError(f"{name} {device}: CUDA is not available here (this PyTorch "
                                  f"build or machine has no GPU); use cpu", field=name)
        if d.index is not None and d.index >= torch.cuda.device_count():
            raise InputValueError(f"{name} {device}: only {torch.cuda.device_count()} CUDA "
                                  f"device(s)", field=name)
    return device


# ------------------------------------------------------------------------------- paths


def check_input_file(name: str, path: str | Path) -> Path:
    p = Path(path).expanduser()
    if p.is_dir():
        raise UserError(f"{name} {path}: is a directory, not a file")
    if not p.is_file():
        raise UserError(f"{name} {path}: file not found")
    return p


def check_input_dir(name: str, path: str | Path) -> Path:
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise UserError(f"{name} {path}: is a file, not a folder")
    if not p.is_dir():
        raise UserError(f"{name} {path}: folder not found")
    return p


def check_output_dir(name: str, path: str | Path) -> Path:
    """``path`` if it is a folder or can become one (no file in the way)."""
    p = Path(path).expanduser()
    for q in (p, *p.parents):
        if q.exists():
            if not q.is_dir():
                raise UserError(f"{name} {path}: {q} is a file, not a folder")
            if not os.access(q, os.W_OK | os.X_OK):
                raise UserError(f"{name} {path}: {q} is not writable")
            break
    return p


# ------------------------------------------------------------------------------- types

_SCALARS = {"int": (int,), "float": (int, float), "str": (str,), "bool": (bool,)}


def _type_error(name: str, expected: str, value: Any) -> InputValueError:
    hint = ""
    if expected == "float" and isinstance(value, str) and "e" in value.lower():
        try:
            float(value)
            hint = f" (YAML reads {value} as text: write it with a decimal point, e.g. " \
                   f"{float(value):.1e}".replace("e-0", "e-").replace("e+0", "e+") + ")"
        except ValueError:
            pass
    word = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
            "list": "a list", "tuple": "a list", "dict": "a mapping"}[expected]
    return InputValueError(f"{name} must be {word}, got {_fmt(value)}{hint}", field=name)


def _check_value(name: str, ann: str, value: Any) -> None:
    parts = [p.strip() for p in ann.split("|")]
    if "None" in parts:
        if value is None:
            return
        parts.remove("None")
    if len(parts) != 1:
        return
    base, _, inner = parts[0].partition("[")
    inner = inner.removesuffix("]")
    if base in _SCALARS:
        ok = isinstance(value, _SCALARS[base]) and (base == "bool" or not isinstance(value, bool))
        if not ok:
            raise _type_error(name, base, value)
    elif base in ("list", "tuple"):
        if not isinstance(value, list | tuple):
            raise _type_error(name, base, value)
        items = [s.strip() for s in inner.split(",")] if inner else []
        if base == "tuple" and items and items[-1] != "...":
            if len(value) != len(items):
                raise InputValueError(f"{name} must have {len(items)} elements, got "
                                      f"{len(value)}", field=name)
            for i, (it, v) in enumerate(zip(items, value, strict=True)):
                _check_value(f"{name}[{i}]", it, v)
        elif items:
            for i, v in enumerate(value):
                _check_value(f"{name}[{i}]", items[0], v)
    elif base == "dict" and not isinstance(value, dict):
        raise _type_error(name, base, value)


def check_types(obj: Any, prefix: str = "") -> None:
    """Checks each field of dataclass ``obj`` against its annotation (``int``, ``float``,
    ``str``, ``bool``, ``X | None``, ``list[...]``, ``tuple[...]``, ``dict[...]``).

    Raises:
        InputValueError: naming the field, e.g. ``lr_max must be a number, got 'fast'``.
    """
    for f in dc.fields(obj):
        ann = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
        _check_value(prefix + f.name, ann, getattr(obj, f.name))


# ----------------------------------------------------------------------------- argparse


def _arg_type(convert, check, label: str):
    def parse(text: str):
        try:
            value = convert(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {label}, got {text!r}") from None
        try:
            check(value)
        except InputValueError as e:
            raise argparse.ArgumentTypeError(str(e).removeprefix("value ")) from None
        return value

    parse.__name__ = label  # argparse names the type in its messages
    return parse


def int_at_least(lo: int):
    """An argparse ``type=``: an integer ≥ ``lo``."""
    return _arg_type(int, lambda v: check_range("value", v, lo=lo, integer=True), "an integer")


def float_between(lo: float | None = None, hi: float | None = None, *, lo_open: bool = False):
    """An argparse ``type=``: a finite number in [lo, hi] (``lo_open``: (lo, hi])."""
    return _arg_type(float, lambda v: check_range("value", v, lo=lo, hi=hi, lo_open=lo_open),
                     "a number")


def grid_resolution(multiple_of: int | None = None, grids: int = 1):
    """An argparse ``type=``: a grid resolution that fits in memory (see :func:`check_grid`)."""
    return _arg_type(int, lambda v: check_grid("value", v, multiple_of=multiple_of, grids=grids),
                     "an integer")


# ---------------------------------------------------------------------------- run lock


class RunLock:
    """An exclusive lock on a run folder (``DIR/.lock``), held while the process lives.

    ``flock`` locks belong to the open file: the kernel drops them when the process ends,
    however it ends (``kill -9`` included), so a killed run never leaves a stale lock.

    ``wait=True`` waits for the holder instead (a short read-merge-write of a shared file,
    e.g. ``benchmarks/learning_curve.py``'s table).

    Raises:
        UserError: another live process holds the folder (its pid is named); not with
            ``wait``.
    """

    def __init__(self, folder: str | Path, what: str = "--out", *, wait: bool = False):
        import fcntl

        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        path = self.folder / ".lock"
        self._fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX if wait else fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = os.read(self._fd, 64).decode(errors="replace").strip() or "?"
            os.close(self._fd)
            self._fd = None
            raise UserError(f"{what} {folder}: another live run (pid {holder}) is writing "
                            f"there; wait for it or choose another folder") from None
        os.ftruncate(self._fd, 0)
        os.write(self._fd, f"{os.getpid()}\n".encode())

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the file drops the lock
            self._fd = None

    def __enter__(self) -> RunLock:
        return self

    def __exit__(self, *exc) -> None:
        self.release()


def load_config_mapping(flag: str, path: str | Path, what: str) -> dict:
    """The YAML mapping of a ``--config`` file (``{}`` when empty), or one clear UserError:
    missing or unreadable file, not YAML, or not a mapping of ``what``'s fields."""
    import yaml

    p = check_input_file(flag, path)
    try:
        loaded = yaml.safe_load(p.read_text())
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        raise UserError(f"{flag} {path}: not YAML ({e})") from e
    if loaded is not None and not isinstance(loaded, dict):
        raise UserError(f"{flag} {path}: a {what} file is a mapping of fields, got "
                        f"{type(loaded).__name__}")
    return loaded or {}


def _input_value_error(message: str, field: str | None) -> InputValueError:
    return InputValueError(message, field=field)
