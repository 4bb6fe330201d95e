"""Prediction windows: split blocks, masks, padding/chunking, validation errors, dataset / recording builders."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from swarmrt.dataformat import MANIFEST, frame_columns, sha256
from swarmrt.dataset.importers import Recording
from swarmrt.predictor.windows import (
    Windows,
    concat_windows,
    windows_from_dataset,
    windows_from_frames,
    windows_from_recording,
)
from swarmrt.trajectory import Trajectory4D


def _grid(K: int, M: int) -> np.ndarray:
    """pos (K, M, 3) whose x is the frame index and y the agent index: windows are traceable."""
    pos = np.zeros((K, M, 3))
    pos[..., 0] = np.arange(K)[:, None]
    pos[..., 1] = np.arange(M)[None, :]
    return pos


def test_windows_never_cross_a_split_boundary():
    K = 60
    split = np.array(["train"] * 30 + ["val"] * 15 + ["test"] * 15)
    w = windows_from_frames(_grid(K, 3), split, "train")
    assert w.past.shape == (30 - 20 + 1, 3, 8, 3) and w.future.shape == (11, 3, 12, 3) and w.mask.all()
    last = w.future[:, 0, -1, 0]
    assert last.max() == 29 and w.past[:, 0, 0, 0].min() == 0  # every frame inside [0, 30)
    np.testing.assert_array_equal(w.meta["start"], np.arange(11))
    # the 15-frame blocks are too short for 8 + 12: no window, none spanning val -> test
    assert len(windows_from_frames(_grid(K, 3), split, "val")) == 0
    assert len(windows_from_frames(_grid(K, 3), split, "test")) == 0
    # all blocks (which_split None) still keep each window inside one block
    allw = windows_from_frames(_grid(K, 3), split, None, stride=2)
    span = allw.future[:, 0, -1, 0] - allw.past[:, 0, 0, 0]
    assert np.all(span == 19) and np.all(allw.future[:, 0, -1, 0] < 30)
    # a split that comes back later is a separate block
    split2 = np.array(["train"] * 25 + ["test"] * 10 + ["train"] * 25)
    w2 = windows_from_frames(_grid(K, 2), split2, "train", stride=1)
    starts = w2.meta["start"]
    assert len(w2) == 6 + 6 and np.all((starts + 20 <= 25) | (starts >= 35))


def test_stride_and_consecutive_frames():
    w = windows_from_frames(_grid(40, 1), None, None, obs=8, pred=12, stride=5, rate_hz=2.5)
    np.testing.assert_array_equal(w.meta["start"], [0, 5, 10, 15, 20])
    np.testing.assert_array_equal(w.past[1, 0, :, 0], np.arange(5, 13))
    np.testing.assert_array_equal(w.future[1, 0, :, 0], np.arange(13, 25))
    assert w.rate_hz == 2.5 and w.obs == 8 and w.pred == 12
    w.check(8, 12)
    with pytest.raises(ValueError, match="expected 8 past / 10 future"):
        w.check(8, 10)


def test_mask_marks_agents_present_in_the_whole_window():
    pos = _grid(30, 3)
    pos[5, 1] = np.nan  # agent 1 absent at frame 5: out of windows starting 0..5
    pos[25:, 2] = np.nan  # agent 2 leaves at frame 25: out of windows starting >= 6
    pos[0, 0] = np.nan  # agent 0 absent at frame 0: out of window 0 only
    w = windows_from_frames(pos, None, None)
    assert len(w) == 11 and w.past.shape[1] == 2  # A = most agents present in one window
    np.testing.assert_array_equal(w.mask.sum(1), [1] + [2] * 10)
    # present agents packed first, padding is NaN
    assert np.all(np.isnan(w.past[~w.mask])) and np.all(np.isfinite(w.past[w.mask]))
    assert w.past[0, 0, 0, 1] == 2  # only agent 2 in window 0
    np.testing.assert_array_equal(w.past[1, :2, 0, 1], [0, 2])  # agents 0 and 2 in window 1
    np.testing.assert_array_equal(w.past[10, :2, 0, 1], [0, 1])  # agents 0 and 1 in window 10
    assert w.n_agents == 21


def test_max_agents_chunks_without_losing_agents():
    w = windows_from_frames(_grid(20, 7), None, None, max_agents=3)
    assert len(w) == 3 and w.past.shape[1] == 3  # 3 + 3 + 1
    assert w.n_agents == 7 and list(w.mask.sum(1)) == [3, 3, 1]
    assert sorted(w.past[w.mask][:, 0, 1]) == list(range(7))
    assert len(windows_from_frames(_grid(20, 7), None, None, min_agents=8)) == 0


def test_validation_errors():
    past, fut, mask = np.zeros((2, 3, 8, 3)), np.zeros((2, 3, 12, 3)), np.ones((2, 3), bool)
    Windows(past, fut, mask, 10.0)
    bad = past.copy()
    bad[1, 2, 4, 0] = np.nan
    with pytest.raises(ValueError, match="past: non-finite value for present agent 2 of window 1"):
        Windows(bad, fut, mask, 10.0)
    m2 = mask.copy()
    m2[1, 2] = False
    Windows(bad, fut, m2, 10.0)  # absent agents may be NaN
    badf = fut.copy()
    badf[0, 0, -1] = np.inf
    with pytest.raises(ValueError, match="future: non-finite"):
        Windows(past, badf, mask, 10.0)
    with pytest.raises(ValueError, match="past must be"):
        Windows(np.zeros((2, 3, 8, 2)), fut, mask, 10.0)
    with pytest.raises(ValueError, match="future must be"):
        Windows(past, np.zeros((2, 4, 12, 3)), mask, 10.0)
    with pytest.raises(ValueError, match="mask must be"):
        Windows(past, fut, np.ones((2, 2), bool), 10.0)
    with pytest.raises(ValueError, match="rate_hz"):
        Windows(past, fut, mask, 0.0)
    with pytest.raises(ValueError, match=r"pos must be \(K, M, 3\)"):
        windows_from_frames(np.zeros((30, 3)))
    with pytest.raises(ValueError, match=r"split must be \(K,\)"):
        windows_from_frames(_grid(30, 3), np.array(["train"] * 29), "train")
    with pytest.raises(ValueError, match="obs >= 2"):
        windows_from_frames(_grid(30, 3), obs=1)


def test_concat_pads_agents():
    a = windows_from_frames(_grid(21, 2), None, None, source="a")
    b = windows_from_frames(_grid(20, 4), None, None, source="b")
    c = concat_windows([a, b])
    assert c.past.shape == (3, 4, 8, 3) and list(c.mask.sum(1)) == [2, 2, 4]
    assert c.meta["source"] == ["a", "a", "b"] and list(c.meta["start"]) == [0, 1, 0]
    with pytest.raises(ValueError, match="mixed"):
        concat_windows([a, windows_from_frames(_grid(20, 1), None, None, pred=11)])


def test_windows_from_recording_masks_absent_agents():
    dt = 0.4
    t0 = np.arange(30) * dt
    line = lambda t, y: np.column_stack([t, np.full_like(t, y), np.zeros_like(t)])  # noqa: E731
    tracks = {
        "a": Trajectory4D(t0, line(t0, 0.0)),
        "b": Trajectory4D(t0[5:25], line(t0[5:25], 1.0)),  # present frames 5..24
    }
    rec = Recording("r", tracks, 2.5)
    w = windows_from_recording(rec, 8, 12, 1)
    assert len(w) == 11 and w.rate_hz == 2.5
    both = np.flatnonzero(w.mask.sum(1) == 2)
    np.testing.assert_array_equal(w.meta["start"][both], [5])
    np.testing.assert_allclose(w.future[:, 0, -1, 0] - w.past[:, 0, -1, 0], 12 * dt)
    assert w.meta["source"] == ["r"] * 11


def _write_dataset(root, scenarios: dict[str, tuple[np.ndarray, np.ndarray]]) -> None:
    man = {"schema_version": 1, "frame_rate_hz": 10.0, "scenarios": {}}
    for name, (pos, split) in scenarios.items():
        K, M, _ = pos.shape
        path = root / f"{name}.frames.csv"
        with open(path, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(frame_columns(M))
            for k in range(K):
                per = np.concatenate([np.r_[pos[k, i], np.zeros(6)] for i in range(M)])
                wr.writerow([k * 0.1, *per.tolist(), 0, 1, split[k]])
        man["scenarios"][name] = {"files": {"frames": {"path": path.name, "sha256": sha256(path)}}}
    (root / MANIFEST).write_text(json.dumps(man))


def test_windows_from_dataset_concatenates_scenarios(tmp_path):
    s1 = np.array(["train"] * 30 + ["val"] * 5 + ["test"] * 25)
    s2 = np.array(["train"] * 22 + ["test"] * 20)
    _write_dataset(tmp_path, {"S1": (_grid(60, 3), s1), "S2": (_grid(42, 3) + 100.0, s2)})
    w = windows_from_dataset(tmp_path, None, "test")
    assert w.past.shape == (6 + 1, 3, 8, 3) and w.mask.all() and w.rate_hz == 10.0
    assert w.meta["source"] == ["S1"] * 6 + ["S2"] and w.meta["split"] == "test"
    assert w.past[:6, 0, 0, 0].min() == 35 and w.past[6, 0, 0, 0] == 122  # inside the test blocks
    tr = windows_from_dataset(tmp_path, "S2", "train", stride=3)
    assert len(tr) == 1
    empty = windows_from_dataset(tmp_path, ["S1", "S2"], "val")  # 5-frame val block: no window
    assert len(empty) == 0 and empty.past.shape[2:] == (8, 3) and empty.future.shape[2:] == (12, 3)
