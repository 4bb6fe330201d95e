"""Prediction windows: past ``obs`` frames → future ``pred`` frames, scene-level (all agents of a frame window).

A :class:`Windows` holds ``B`` windows of up to ``A`` agents each, in metres, world frame, sampled at
``rate_hz``:

* ``past (B, A, obs, 3)``, ``future (B, A, pred, 3)`` — frame ``obs - 1`` of ``past`` is the last observation,
  ``future[:, :, 0]`` is the next frame;
* ``mask (B, A)`` bool — the agent is present (finite) in *every* frame of the window; padded or partial agents
  are False and their ``past``/``future`` are NaN;
* ``meta`` — ``source`` (list of B str: recording / scenario), ``start`` ((B,) int: first frame index of the
  window in its source's frame grid) plus builder notes.

Builders never let a window cross a change of split: :func:`windows_from_frames` cuts the frames into contiguous
split blocks (:func:`swarmrt.dataformat.split_blocks`) and windows live inside one block.

No torch here: the classical predictors and the agents use these arrays directly; the learned models convert.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmrt.dataformat import split_blocks

OBS, PRED = 8, 12


@dataclass
class Windows:
    """Scene-level prediction windows (see module doc). Validated on construction (ValueError)."""

    past: np.ndarray
    future: np.ndarray
    mask: np.ndarray
    rate_hz: float
    meta: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.past = np.asarray(self.past, dtype=float)
        self.future = np.asarray(self.future, dtype=float)
        self.mask = np.asarray(self.mask, dtype=bool)
        p, f, m = self.past, self.future, self.mask
        if p.ndim != 4 or p.shape[-1] != 3:
            raise ValueError(f"Windows.past must be (B, A, obs, 3), got {p.shape}")
        if f.ndim != 4 or f.shape[-1] != 3 or f.shape[:2] != p.shape[:2]:
            raise ValueError(
                f"Windows.future must be (B, A, pred, 3) with past's B, A {p.shape[:2]}, got {f.shape}"
            )
        if m.shape != p.shape[:2]:
            raise ValueError(f"Windows.mask must be (B, A) = {p.shape[:2]}, got {m.shape}")
        if p.shape[2] < 2 or f.shape[2] < 1:
            raise ValueError(
                f"Windows need obs >= 2 and pred >= 1 frames, got obs={p.shape[2]} pred={f.shape[2]}"
            )
        if not self.rate_hz or self.rate_hz <= 0:
            raise ValueError(f"Windows.rate_hz must be positive, got {self.rate_hz!r}")
        for name, arr in (("past", p), ("future", f)):
            bad = m & ~np.all(np.isfinite(arr), axis=(2, 3))
            if np.any(bad):
                b, a = np.argwhere(bad)[0]
                raise ValueError(
                    f"Windows.{name}: non-finite value for present agent {a} of window {b} "
                    f"({int(bad.sum())} present agent(s) affected); mark absent agents False in mask"
                )

    @property
    def obs(self) -> int:
        return self.past.shape[2]

    @property
    def pred(self) -> int:
        return self.future.shape[2]

    def __len__(self) -> int:
        return self.past.shape[0]

    @property
    def n_agents(self) -> int:
        """Present agent-windows (``mask.sum()``): the count ADE/FDE average over."""
        return int(self.mask.sum())

    def check(self, obs: int = OBS, pred: int = PRED) -> Windows:
        """Raise ValueError unless the windows have exactly ``obs`` past and ``pred`` future frames."""
        if self.obs != obs or self.pred != pred:
            raise ValueError(f"expected {obs} past / {pred} future frames, got {self.obs} / {self.pred}")
        return self


def _empty(obs: int, pred: int, rate_hz: float, meta: dict) -> Windows:
    return Windows(np.zeros((0, 0, obs, 3)), np.zeros((0, 0, pred, 3)), np.zeros((0, 0), bool), rate_hz, meta)


def _check_counts(obs: int, pred: int, stride: int) -> None:
    if obs < 2 or pred < 1 or stride < 1:
        raise ValueError(
            f"need obs >= 2, pred >= 1, stride >= 1; got obs={obs}, pred={pred}, stride={stride}"
        )


def _pack(
    seqs: list[np.ndarray], obs: int, rate_hz: float, sources: list[str], starts: list[int], meta: dict
):
    """Per-window (n_i, obs + pred, 3) arrays of present agents → padded Windows."""
    if not seqs:
        return None
    T = seqs[0].shape[1]
    A = max(max(s.shape[0] for s in seqs), 1)
    full = np.full((len(seqs), A, T, 3), np.nan)
    mask = np.zeros((len(seqs), A), bool)
    for b, s in enumerate(seqs):
        full[b, : s.shape[0]] = s
        mask[b, : s.shape[0]] = True
    meta = {**meta, "source": sources, "start": np.asarray(starts, int)}
    return Windows(full[:, :, :obs], full[:, :, obs:], mask, rate_hz, meta)


def _scan(
    pos: np.ndarray,
    lo: int,
    hi: int,
    obs: int,
    pred: int,
    stride: int,
    max_agents: int | None,
    min_agents: int,
    source: str,
    seqs: list,
    sources: list,
    starts: list,
) -> None:
    """Append the windows of frames [lo, hi) of ``pos (K, M, 3)``: present agents only, chunked by max_agents."""
    T = obs + pred
    for s in range(lo, hi - T + 1, stride):
        seg = pos[s : s + T]  # (T, M, 3)
        present = np.flatnonzero(np.all(np.isfinite(seg), axis=(0, 2)))
        if present.size < max(min_agents, 1):
            continue
        cap = max_agents or present.size
        for c in range(0, present.size, cap):
            seqs.append(np.transpose(seg[:, present[c : c + cap]], (1, 0, 2)))
            sources.append(source)
            starts.append(s)


def windows_from_frames(
    pos: np.ndarray,
    split: np.ndarray | None = None,
    which_split: str | None = None,
    obs: int = OBS,
    pred: int = PRED,
    stride: int = 1,
    rate_hz: float = 10.0,
    max_agents: int | None = None,
    min_agents: int = 1,
    source: str = "",
) -> Windows:
    """Windows from a frame grid ``pos (K, M, 3)`` [m] (NaN = agent absent at that frame).

    ``split (K,)`` labels each frame; windows are built inside each contiguous block (never across a change of
    label) and only in blocks labelled ``which_split`` (all blocks when None). Window starts step by ``stride``
    frames from each block's start. An agent enters a window only if finite in all ``obs + pred`` frames; windows
    with fewer than ``min_agents`` such agents are skipped; more than ``max_agents`` are split over several
    windows (same ``start``), so no agent-window is lost. A = the largest agent count. B may be 0.
    """
    _check_counts(obs, pred, stride)
    pos = np.asarray(pos, dtype=float)
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError(f"windows_from_frames: pos must be (K, M, 3), got {pos.shape}")
    K = pos.shape[0]
    if split is None:
        blocks = [(None, 0, K)]
    else:
        split = np.asarray(split)
        if split.shape != (K,):
            raise ValueError(f"windows_from_frames: split must be (K,) = ({K},), got {split.shape}")
        blocks = split_blocks(split) if K else []
    seqs: list = []
    sources: list = []
    starts: list = []
    for name, lo, hi in blocks:
        if which_split is None or name == which_split:
            _scan(pos, lo, hi, obs, pred, stride, max_agents, min_agents, source, seqs, sources, starts)
    meta = {"split": which_split, "obs": obs, "pred": pred, "stride": stride}
    return _pack(seqs, obs, rate_hz, sources, starts, meta) or _empty(
        obs, pred, rate_hz, {**meta, "source": [], "start": np.zeros(0, int)}
    )


def windows_from_recording(
    rec,
    obs: int = OBS,
    pred: int = PRED,
    stride: int = 1,
    max_agents: int | None = 64,
    min_agents: int = 1,
    rate_hz: float | None = None,
) -> Windows:
    """Windows from a :class:`swarmrt.dataset.importers.Recording` resampled by ``rec.frames(rate_hz)``.

    Agents outside their track's time span are NaN there and so masked out of windows that touch it; windows
    with more than ``max_agents`` present agents (ETH/UCY reaches ~75) are chunked (see :func:`windows_from_frames`).
    """
    _, pos = rec.frames(rate_hz)
    rate = float(rate_hz or rec.rate_hz)
    split = rec.meta.get("split")  # per-frame labels of a swarmrt dataset recording (same 10 Hz grid)
    split = None if split is None or len(split) != pos.shape[0] else np.asarray(split)
    return windows_from_frames(
        pos, split, None, obs, pred, stride, rate, max_agents, min_agents, source=rec.name
    )


def concat_windows(parts: list[Windows]) -> Windows:
    """Concatenate along B (padding A to the largest); all parts must share obs, pred and rate_hz."""
    parts = [p for p in parts if p is not None]
    if not parts:
        raise ValueError("concat_windows: nothing to concatenate")
    obs, pred, rate = parts[0].obs, parts[0].pred, parts[0].rate_hz
    for p in parts:
        if (p.obs, p.pred) != (obs, pred) or abs(p.rate_hz - rate) > 1e-9:
            raise ValueError(
                f"concat_windows: mixed shapes/rates ({p.obs}/{p.pred} @ {p.rate_hz} Hz vs {obs}/{pred} @ {rate} Hz)"
            )
    A = max(max(p.past.shape[1] for p in parts), 1)

    def pad(x: np.ndarray, fill) -> np.ndarray:
        w = [(0, 0), (0, A - x.shape[1])] + [(0, 0)] * (x.ndim - 2)
        return np.pad(x, w, constant_values=fill)

    meta = {k: v for k, v in parts[0].meta.items() if k not in ("source", "start")}
    meta["source"] = [s for p in parts for s in p.meta.get("source", [""] * len(p))]
    meta["start"] = np.concatenate([np.asarray(p.meta.get("start", np.zeros(len(p))), int) for p in parts])
    return Windows(
        np.concatenate([pad(p.past, np.nan) for p in parts]),
        np.concatenate([pad(p.future, np.nan) for p in parts]),
        np.concatenate([pad(p.mask, False) for p in parts]),
        rate,
        meta,
    )


def windows_from_dataset(
    path: str | Path,
    scenarios: list[str] | str | None = None,
    split: str | None = "train",
    obs: int = OBS,
    pred: int = PRED,
    stride: int = 1,
) -> Windows:
    """Windows of one split of a swarmrt dataset, scenarios concatenated (A = number of UAVs, 3).

    ``scenarios`` None = all in the manifest. B may be 0 (no block of the split is ``obs + pred`` frames long).
    """
    from swarmrt.dataformat import Dataset

    ds = Dataset(path)
    names = (
        ds.scenarios
        if scenarios is None
        else ([scenarios] if isinstance(scenarios, str) else list(scenarios))
    )
    rate = float(ds.manifest.get("frame_rate_hz", 10.0))
    parts = []
    for sc in names:
        f = ds.frames(sc)
        parts.append(windows_from_frames(f.pos, f.split, split, obs, pred, stride, rate, source=sc))
    w = concat_windows(parts)
    w.meta["split"] = split
    return w


def windows_from_eth_ucy(
    root: str | Path,
    scene: str,
    split: str,
    obs: int = OBS,
    pred: int = PRED,
    stride: int = 1,
    max_agents: int = 64,
) -> Windows:
    """All files of ``root/<scene>/<split>/`` (ETH/UCY leave-one-out layout, 2.5 Hz) as one Windows."""
    from swarmrt.dataset.importers import load_eth_ucy_scene

    recs = load_eth_ucy_scene(root, scene, split)
    w = concat_windows([windows_from_recording(r, obs, pred, stride, max_agents) for r in recs])
    w.meta.update(scene=scene, split=split)
    return w
