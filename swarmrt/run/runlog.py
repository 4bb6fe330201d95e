"""The run folder: what a finished run leaves on disk, every file written atomically.

Layout of ``out_dir`` (created if missing)::

    metrics.json        the ``metrics`` dict (strict JSON; NaN/inf -> null, see swarmrt.fileio)
    ticks.csv           one row per tick, columns below
    trajectories_3d.png 3-D trajectories with ground projection
    distances.png       pair distances vs d_ref and d_min
    tracking.png        tracking error per UAV

``ticks.csv`` columns, in order (SI units: s, m)::

    t,
    uav{i}_x, uav{i}_y, uav{i}_z, uav{i}_ref_x, uav{i}_ref_y, uav{i}_ref_z, uav{i}_track_err   for i = 0..M-1
    d_{i}_{j}                                                                                  for each pair
    <extra columns>                                                                            in given order

Floats are written with Python's shortest round-trip ``repr`` (``nan``/``inf`` spelled as such), so
:func:`read_ticks_csv` gives the arrays back bit for bit.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmrt.fileio import PathLike, atomic_open, atomic_write_json
from swarmrt.metrics import DRef, Pair, all_pairs, pair_distances, tracking_errors

METRICS_JSON = "metrics.json"
TICKS_CSV = "ticks.csv"
PLOT_TRAJECTORIES = "trajectories_3d.png"
PLOT_DISTANCES = "distances.png"
PLOT_TRACKING = "tracking.png"

_AXES = ("x", "y", "z")
_RE_POS = re.compile(r"^uav(\d+)_([xyz])$")
_RE_REF = re.compile(r"^uav(\d+)_ref_([xyz])$")
_RE_ERR = re.compile(r"^uav(\d+)_track_err$")
_RE_PAIR = re.compile(r"^d_(\d+)_(\d+)$")


def _reserved(name: str) -> bool:
    return name == "t" or any(r.match(name) for r in (_RE_POS, _RE_REF, _RE_ERR, _RE_PAIR))


@dataclass
class Ticks:
    """Contents of ``ticks.csv``: ``t`` (K,) [s], ``pos``/``ref`` (K, M, 3) [m], ``track_err`` (K, M) [m],
    ``pair_dist`` (K, P) [m] for ``pairs``, and ``extra`` name -> (K,)."""

    t: np.ndarray
    pos: np.ndarray
    ref: np.ndarray
    track_err: np.ndarray
    pair_dist: np.ndarray
    pairs: list[Pair]
    extra: dict[str, np.ndarray] = field(default_factory=dict)


def _fmt(x: float) -> str:
    return repr(float(x))


def write_ticks_csv(
    path: PathLike,
    *,
    t: np.ndarray,
    pos: np.ndarray,
    ref: np.ndarray,
    pairs: Sequence[Pair] | None = None,
    extra_columns: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write ``ticks.csv`` (layout in the module docstring) atomically; ``pairs=None`` means all pairs."""
    t = np.asarray(t, dtype=float).reshape(-1)
    pos = np.asarray(pos, dtype=float)
    ref = np.asarray(ref, dtype=float)
    k, m = t.shape[0], pos.shape[1] if pos.ndim == 3 else -1
    if pos.shape != (k, m, 3) or ref.shape != pos.shape:
        raise ValueError(f"need t (K,), pos and ref (K, M, 3); got {t.shape}, {pos.shape}, {ref.shape}")
    err = tracking_errors(pos, ref)
    dist, pairs = pair_distances(pos, pairs)
    extra = {str(n): np.asarray(v, dtype=float).reshape(-1) for n, v in (extra_columns or {}).items()}
    for name, col in extra.items():
        if _reserved(name):
            raise ValueError(f"extra column name {name!r} collides with a ticks.csv column")
        if col.shape != (k,):
            raise ValueError(f"extra column {name!r} must have shape ({k},), got {col.shape}")

    header = ["t"]
    blocks = [t[:, None]]
    for i in range(m):
        header += [f"uav{i}_{a}" for a in _AXES] + [f"uav{i}_ref_{a}" for a in _AXES] + [f"uav{i}_track_err"]
        blocks += [pos[:, i], ref[:, i], err[:, i, None]]
    header += [f"d_{i}_{j}" for i, j in pairs]
    blocks.append(dist)
    header += list(extra)
    blocks += [c[:, None] for c in extra.values()]
    table = np.concatenate(blocks, axis=1) if k else np.zeros((0, len(header)))

    with atomic_open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in table:
            w.writerow([_fmt(x) for x in row])
    return Path(path)


def read_ticks_csv(path: PathLike) -> Ticks:
    """Read a ``ticks.csv`` written by :func:`write_ticks_csv` back into arrays."""
    with open(path, newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    if not rows or not rows[0] or rows[0][0] != "t":
        raise ValueError(f"{path}: not a ticks.csv (first column must be 't')")
    header, body = rows[0], rows[1:]
    data = np.array([[float(x) for x in r] for r in body], dtype=float).reshape(len(body), len(header))
    m = 1 + max((int(mt.group(1)) for h in header if (mt := _RE_POS.match(h))), default=-1)
    k = data.shape[0]
    pos, ref = np.full((k, m, 3), np.nan), np.full((k, m, 3), np.nan)
    err = np.full((k, m), np.nan)
    pairs: list[Pair] = []
    pair_cols: list[np.ndarray] = []
    extra: dict[str, np.ndarray] = {}
    for c, h in enumerate(header):
        col = data[:, c]
        if h == "t":
            t = col.copy()
        elif mt := _RE_POS.match(h):
            pos[:, int(mt.group(1)), _AXES.index(mt.group(2))] = col
        elif mt := _RE_REF.match(h):
            ref[:, int(mt.group(1)), _AXES.index(mt.group(2))] = col
        elif mt := _RE_ERR.match(h):
            err[:, int(mt.group(1))] = col
        elif mt := _RE_PAIR.match(h):
            pairs.append((int(mt.group(1)), int(mt.group(2))))
            pair_cols.append(col)
        else:
            extra[h] = col.copy()
    dist = np.stack(pair_cols, axis=1) if pair_cols else np.zeros((k, 0))
    return Ticks(t=t, pos=pos, ref=ref, track_err=err, pair_dist=dist, pairs=pairs, extra=extra)


def write_run_folder(
    out_dir: PathLike,
    *,
    t: np.ndarray,
    pos: np.ndarray,
    ref: np.ndarray,
    pairs: Sequence[Pair] | None,
    d_ref: DRef | None,
    metrics: Mapping[str, object],
    extra_columns: Mapping[str, np.ndarray] | None = None,
    d_min: float | None = None,
    plots: bool = True,
) -> dict[str, Path]:
    """Write the run folder (layout in the module docstring); returns ``{file name: path}``.

    ``t`` (K,) [s]; ``pos``/``ref`` (K, M, 3) [m]; ``pairs`` the pairs whose distances are logged and plotted
    (None: all pairs); ``d_ref`` desired distances (see :mod:`swarmrt.metrics`); ``d_min`` [m] the safety
    separation drawn in ``distances.png``; ``plots=False`` skips the PNGs.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pos = np.asarray(pos, dtype=float)
    pairs = all_pairs(pos.shape[1]) if pairs is None else list(pairs)
    written = {
        METRICS_JSON: atomic_write_json(out / METRICS_JSON, dict(metrics)),
        TICKS_CSV: write_ticks_csv(
            out / TICKS_CSV, t=t, pos=pos, ref=ref, pairs=pairs, extra_columns=extra_columns
        ),
    }
    if plots:
        from swarmrt import plots as _plots  # matplotlib only when figures are wanted

        written[PLOT_TRAJECTORIES] = _plots.plot_trajectories_3d(pos, ref, out / PLOT_TRAJECTORIES)
        written[PLOT_DISTANCES] = _plots.plot_distances(t, pos, pairs, d_ref, d_min, out / PLOT_DISTANCES)
        written[PLOT_TRACKING] = _plots.plot_tracking(t, pos, ref, out / PLOT_TRACKING)
    return written
