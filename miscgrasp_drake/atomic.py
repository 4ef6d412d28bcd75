"""Atomic file writes: the one definition every writer of the package uses.

A file is written to a temp name next to its destination (``.<name>.<pid>-<token>.tmp``, so
``glob(".*.tmp")`` finds leftovers of a killed process), fsynced, and ``os.replace``d into
place: readers, and a kill (even ``kill -9``), see the whole old file, the whole new one, or
no file; never a partial one. The temp file is removed on any failure. Missing parent
folders are created. Files get the usual permissions (``0o666`` less the umask). A write
that fails (a full disk: ``ENOSPC``, or safetensors' ``SafetensorError`` for it) raises an
``OSError`` that names the destination file.

Standard library only: ``learning`` (Drake-free) and every other layer may import it.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import IO, Any

__all__ = ["atomic_path", "atomic_write", "atomic_write_bytes", "atomic_write_path",
           "atomic_write_text"]


@contextlib.contextmanager
def atomic_path(path: str | Path) -> Iterator[Path]:
    """Yields a fresh (empty, exclusively created) temp path next to ``path``; on a clean
    exit fsyncs it and renames it onto ``path``, on an exception removes it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    while True:
        tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
        try:
            os.close(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
            break
        except FileExistsError:  # pragma: no cover - 32 random bits collided
            continue
    usual = os.stat(tmp).st_mode & 0o777  # 0o666 less the umask
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        # A writer that recreates the file (safetensors does) leaves its own mode, 0o600.
        os.chmod(tmp, usual)
        os.replace(tmp, path)
    except Exception as e:
        named = _naming(e, path, tmp)
        if named is None:
            raise
        raise named from e
    finally:
        tmp.unlink(missing_ok=True)


#: errno in the text of an error that a writer's own library raises for an I/O failure
#: (safetensors: ``IoError(Os { code: 28, kind: StorageFull, … })``).
_ERRNO_IN_TEXT = re.compile(r"\bcode: (\d+)\b")


def _naming(error: Exception, path: Path, tmp: Path) -> OSError | None:
    """The ``OSError`` that says which file could not be written (a full disk raises
    ``ENOSPC`` with no file name, safetensors its own ``SafetensorError``); None where the
    error is not a write failure of ``path`` (another file, or not I/O)."""
    if isinstance(error, OSError):
        if error.filename not in (None, str(tmp), tmp) or error.errno is None:
            return None
        return OSError(error.errno, error.strerror or os.strerror(error.errno), str(path))
    if type(error).__name__ == "SafetensorError":  # not imported: this module is stdlib-only
        m = _ERRNO_IN_TEXT.search(str(error))
        if m:
            code = int(m.group(1))
            return OSError(code, os.strerror(code), str(path))
        if "Error while serializing" in str(error) or "IoError" in str(error):
            return _io_error(path, error)
    if isinstance(error, RuntimeError) and "PytorchStreamWriter failed writing" in str(error):
        return _io_error(path, error)  # torch.save on a full disk
    return None


def _io_error(path: Path, error: Exception) -> OSError:
    """ENOSPC where the destination's file system is full, else EIO with the writer's text."""
    try:
        st = os.statvfs(path.parent)
        full = st.f_bavail * st.f_frsize < 1 << 20
    except OSError:
        full = False
    if full:
        return OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
    return OSError(errno.EIO, f"cannot write ({' '.join(str(error).split())[:200]})", str(path))


def atomic_write(path: str | Path, write: Callable[[IO[Any]], object], mode: str = "w") -> Path:
    """Calls ``write(file)`` on the temp file opened with ``mode`` ("w" text, "wb" binary),
    then renames it onto ``path``. Returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, mode) as f:
        write(f)
    return path


def atomic_write_path(path: str | Path, write: Callable[[Path], object]) -> Path:
    """Calls ``write(temp_path)`` (for writers that take a path: safetensors, ``torch.save``,
    ``savefig``, a subprocess), then renames the temp file onto ``path``. Returns ``path``."""
    path = Path(path)
    with atomic_path(path) as tmp:
        write(tmp)
    return path


def atomic_write_text(path: str | Path, text: str) -> Path:
    return atomic_write(path, lambda f: f.write(text))


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    return atomic_write(path, lambda f: f.write(data), mode="wb")
