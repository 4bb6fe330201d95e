"""Tests for swarmrt.fileio: atomicity, cleanup on error, JSON conversion."""

from __future__ import annotations

import csv
import json
import os

import numpy as np
import pytest

from swarmrt.fileio import (
    atomic_open,
    atomic_path,
    atomic_write_bytes,
    atomic_write_json,
    atomic_write_text,
    to_jsonable,
)


def _names(d) -> list[str]:
    return sorted(p.name for p in d.iterdir())


def test_write_bytes_and_text_leave_no_temp(tmp_path):
    atomic_write_bytes(tmp_path / "a.bin", b"\x00\x01")
    atomic_write_text(tmp_path / "b.txt", "héllo\n")
    assert (tmp_path / "a.bin").read_bytes() == b"\x00\x01"
    assert (tmp_path / "b.txt").read_text(encoding="utf-8") == "héllo\n"
    assert _names(tmp_path) == ["a.bin", "b.txt"]


def test_overwrite_replaces_content(tmp_path):
    p = tmp_path / "x.txt"
    atomic_write_text(p, "old")
    atomic_write_text(p, "new")
    assert p.read_text() == "new"
    assert _names(tmp_path) == ["x.txt"]


def test_new_file_mode_is_not_0600(tmp_path):
    p = atomic_write_text(tmp_path / "m.txt", "x")
    umask = os.umask(0o022)
    os.umask(umask)
    assert p.stat().st_mode & 0o777 == 0o666 & ~umask


def test_exception_keeps_old_file_and_removes_temp(tmp_path):
    p = tmp_path / "keep.txt"
    atomic_write_text(p, "old")
    with pytest.raises(RuntimeError), atomic_open(p, "w") as f:
        f.write("partial")
        raise RuntimeError("boom")
    assert p.read_text() == "old"
    assert _names(tmp_path) == ["keep.txt"]


def test_json_error_keeps_old_file(tmp_path):
    p = tmp_path / "m.json"
    atomic_write_json(p, {"a": 1})
    with pytest.raises(TypeError):
        atomic_write_json(p, {"a": object()})
    assert json.loads(p.read_text()) == {"a": 1}
    assert _names(tmp_path) == ["m.json"]


def test_atomic_open_csv_streaming(tmp_path):
    p = tmp_path / "t.csv"
    with atomic_open(p, "w", newline="") as f:
        assert not p.exists()  # nothing visible until the block ends
        w = csv.writer(f)
        w.writerow(["a", "b"])
        w.writerow([1, 2])
    assert p.read_text().splitlines() == ["a,b", "1,2"]
    assert _names(tmp_path) == ["t.csv"]


def test_atomic_open_refuses_append(tmp_path):
    with pytest.raises(ValueError), atomic_open(tmp_path / "a.txt", "a"):
        pass


def test_atomic_path_keeps_suffix_and_cleans_up(tmp_path):
    p = tmp_path / "arr.npy"
    with atomic_path(p) as tmp:
        assert tmp.suffix == ".npy" and tmp.parent == tmp_path
        np.save(tmp, np.arange(3))
    assert np.array_equal(np.load(p), np.arange(3))
    with pytest.raises(ValueError), atomic_path(p) as tmp:
        tmp.write_bytes(b"garbage")
        raise ValueError("fail")
    assert np.array_equal(np.load(p), np.arange(3))
    assert _names(tmp_path) == ["arr.npy"]


def test_json_numpy_and_nonfinite(tmp_path):
    obj = {
        "f": np.float32(1.5),
        "i": np.int64(3),
        "b": np.bool_(True),
        "arr": np.array([[1.0, np.nan], [np.inf, -2.0]]),
        "nan": float("nan"),
        "tup": (1, 2),
        (0, 1): 0.8,
        "path": tmp_path,
    }
    p = atomic_write_json(tmp_path / "o.json", obj)
    back = json.loads(p.read_text())
    assert back == {
        "f": 1.5,
        "i": 3,
        "b": True,
        "arr": [[1.0, None], [None, -2.0]],
        "nan": None,
        "tup": [1, 2],
        "0-1": 0.8,
        "path": str(tmp_path),
    }
    assert "NaN" not in p.read_text() and p.read_text().endswith("\n")


def test_to_jsonable_zero_dim_array():
    assert to_jsonable(np.array(2.0)) == 2.0
    assert to_jsonable(np.array(np.nan)) is None
