"""Atomic file writes: a reader never sees a half-written file.

Every writer goes to a temporary file in the *same directory* as the target (so ``os.replace`` is an atomic
rename on one filesystem), flushes and ``fsync``s it, then renames it over the target and ``fsync``s the
directory. On any exception the temporary file is removed and an existing target is left untouched.

* :func:`atomic_write_bytes`, :func:`atomic_write_text`, :func:`atomic_write_json` -- whole-payload writers.
* :func:`atomic_open` -- context manager yielding a file object, for streaming writers (``csv.writer``,
  ``Figure.savefig(f, format="png")``: give ``format`` explicitly, a file object has no suffix).
* :func:`atomic_path` -- context manager yielding a temporary *path* (same suffix as the target) for APIs
  that insist on a file name (``np.save``, ``savefig(path)``).

The parent directory must exist (nothing here creates directories). The final file gets the mode of the
file it replaces, or ``0o666 & ~umask`` for a new file (``mkstemp`` alone would leave ``0o600``).

JSON (:func:`to_jsonable`): numpy scalars become Python numbers, numpy arrays nested lists, tuples and sets
lists, ``pathlib.Path`` strings, dict keys strings (tuple keys ``(0, 1)`` become ``"0-1"``). Non-finite floats
(NaN, +-inf) become ``null``: strict JSON has no spelling for them, and a metric that could not be computed
reads as "missing" rather than as a number.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

PathLike = str | os.PathLike[str]

_UMASK: int | None = None


def _umask() -> int:
    """Process umask, read once (``os.umask`` can only be read by setting it)."""
    global _UMASK
    if _UMASK is None:
        old = os.umask(0o022)
        os.umask(old)
        _UMASK = old
    return _UMASK


def _final_mode(path: Path) -> int:
    try:
        return path.stat().st_mode & 0o7777
    except FileNotFoundError:
        return 0o666 & ~_umask()


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _mkstemp(path: Path, suffix: str = ".tmp") -> tuple[int, Path]:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=suffix)
    return fd, Path(tmp)


def _commit(tmp: Path, path: Path) -> None:
    os.chmod(tmp, _final_mode(path))
    os.replace(tmp, path)
    _fsync_dir(path.parent)


def _remove_quietly(tmp: Path) -> None:
    try:
        tmp.unlink()
    except FileNotFoundError:
        pass


@contextmanager
def atomic_open(
    path: PathLike, mode: str = "w", *, encoding: str | None = "utf-8", newline: str | None = None
) -> Iterator[IO[Any]]:
    """Open a temporary file that replaces ``path`` when the ``with`` block exits without error.

    ``mode``: ``"w"``/``"wt"`` (text, ``encoding``/``newline`` apply; pass ``newline=""`` for ``csv``) or
    ``"wb"`` (binary). Append and read modes are refused: they cannot be atomic.
    """
    if mode not in ("w", "wt", "wb"):
        raise ValueError(f"atomic_open supports mode 'w', 'wt' or 'wb', got {mode!r}")
    path = Path(path)
    fd, tmp = _mkstemp(path)
    try:
        if "b" in mode:
            f = os.fdopen(fd, "wb")
        else:
            f = os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        _commit(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


@contextmanager
def atomic_path(path: PathLike) -> Iterator[Path]:
    """Yield a temporary path (same directory, same suffix) that replaces ``path`` on success.

    The caller writes the file by name; it is fsynced and renamed over ``path`` after the block. If the block
    raises, or writes nothing, the temporary file is removed and ``path`` is untouched.
    """
    path = Path(path)
    fd, tmp = _mkstemp(path, suffix=f".tmp{path.suffix}")
    os.close(fd)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"atomic_path: nothing was written to {tmp}")
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        _commit(tmp, path)
    except BaseException:
        _remove_quietly(tmp)
        raise


def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; returns ``Path(path)``."""
    with atomic_open(path, "wb") as f:
        f.write(data)
    return Path(path)


def atomic_write_text(path: PathLike, text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (no newline translation); returns ``Path(path)``."""
    return atomic_write_bytes(path, text.encode(encoding))


def _key(k: Any) -> str:
    if isinstance(k, tuple):
        return "-".join(str(_scalar(x)) for x in k)
    return str(_scalar(k))


def _scalar(x: Any) -> Any:
    if isinstance(x, np.generic):
        return x.item()
    return x


def to_jsonable(obj: Any) -> Any:
    """Recursively convert ``obj`` into plain JSON types (see module docstring); non-finite floats -> None."""
    obj = _scalar(obj)
    if obj is None or isinstance(obj, (bool, int, str)):
        return obj
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, complex):
        raise TypeError("complex numbers are not JSON serialisable")
    if isinstance(obj, np.ndarray):
        return [to_jsonable(x) for x in obj.tolist()] if obj.ndim else to_jsonable(obj.item())
    if isinstance(obj, Mapping):
        return {_key(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, set, frozenset)):
        return [to_jsonable(x) for x in obj]
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if hasattr(obj, "model_dump"):  # pydantic models
        return to_jsonable(obj.model_dump())
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def atomic_write_json(path: PathLike, obj: Any, indent: int | None = 2) -> Path:
    """Write ``obj`` as strict JSON (UTF-8, trailing newline) atomically; see :func:`to_jsonable`."""
    text = json.dumps(to_jsonable(obj), indent=indent, allow_nan=False, ensure_ascii=False)
    return atomic_write_text(path, text + "\n")
