"""Formation and tracking metrics: pure functions over arrays, no I/O.

Conventions (SI units, world frame):

* ``M`` UAVs, ``K`` ticks, ``P`` pairs. A pair is ``(i, j)`` with ``i < j`` (UAV indices).
* ``pos`` ``(K, M, 3)`` [m] flown positions; ``ref`` ``(K, M, 3)`` [m] reference positions.
* ``d_ref`` desired pair distance [m]: an ``(M, M)`` array (NaN or 0 where a pair is not constrained; only
  ``d_ref[i, j]`` with ``i < j`` is read, so the matrix need not be symmetric) or a dict ``{(i, j): d}``
  (either order of the key is accepted).

Formation error of pair ``(i, j)`` at tick ``k`` is the paper's eq. 1, ``C_ij(k) = ||p_i,k - p_j,k|| - d_ref_ij``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import NamedTuple

import numpy as np

Pair = tuple[int, int]
DRef = np.ndarray | Mapping[Pair, float]


def all_pairs(m: int) -> list[Pair]:
    """All ``M (M - 1) / 2`` pairs ``(i, j)``, ``i < j``, in row-major order."""
    return [(i, j) for i in range(m) for j in range(i + 1, m)]


def _d_ref_lookup(d_ref: DRef, i: int, j: int) -> float:
    if isinstance(d_ref, Mapping):
        d = d_ref.get((i, j), d_ref.get((j, i), np.nan))
        return float(d) if d is not None else float("nan")
    return float(np.asarray(d_ref, dtype=float)[i, j])


def constrained_pairs(d_ref: DRef) -> list[Pair]:
    """Pairs ``(i, j)``, ``i < j``, whose ``d_ref`` is finite and > 0, sorted."""
    if isinstance(d_ref, Mapping):
        keys = {(min(i, j), max(i, j)) for (i, j) in d_ref}
        cand: Iterable[Pair] = sorted(keys)
    else:
        cand = all_pairs(np.asarray(d_ref).shape[0])
    out = []
    for i, j in cand:
        d = _d_ref_lookup(d_ref, i, j)
        if np.isfinite(d) and d > 0:
            out.append((i, j))
    return out


def d_ref_vector(pairs: Sequence[Pair], d_ref: DRef) -> np.ndarray:
    """Desired distances ``(P,)`` [m] for ``pairs`` (NaN where ``d_ref`` has none)."""
    return np.array([_d_ref_lookup(d_ref, i, j) for i, j in pairs], dtype=float)


def _as_pos(pos: np.ndarray) -> np.ndarray:
    pos = np.asarray(pos, dtype=float)
    if pos.ndim == 2:
        pos = pos[None]
    if pos.ndim != 3 or pos.shape[2] != 3:
        raise ValueError(f"positions must have shape (K, M, 3), got {pos.shape}")
    return pos


def pair_distances(pos: np.ndarray, pairs: Sequence[Pair] | None = None) -> tuple[np.ndarray, list[Pair]]:
    """Distances ``(K, P)`` [m] for ``pairs`` (default :func:`all_pairs`), and the pair list used.

    ``pos`` ``(K, M, 3)``; an ``(M, 3)`` snapshot is treated as ``K = 1``.
    """
    pos = _as_pos(pos)
    pairs = all_pairs(pos.shape[1]) if pairs is None else [(int(i), int(j)) for i, j in pairs]
    if not pairs:
        return np.zeros((pos.shape[0], 0)), pairs
    idx = np.asarray(pairs, dtype=int)
    dist = np.linalg.norm(pos[:, idx[:, 0]] - pos[:, idx[:, 1]], axis=-1)
    return dist, pairs


def formation_errors(pos: np.ndarray, pairs: Sequence[Pair] | None, d_ref: DRef) -> np.ndarray:
    """Signed formation errors ``(K, P)`` [m], ``||p_i - p_j|| - d_ref_ij`` (eq. 1).

    ``pairs=None`` uses :func:`constrained_pairs` of ``d_ref``.
    """
    pairs = constrained_pairs(d_ref) if pairs is None else list(pairs)
    dist, pairs = pair_distances(pos, pairs)
    return dist - d_ref_vector(pairs, d_ref)[None, :]


def _rms(x: np.ndarray) -> float:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x * x))) if x.size else float("nan")


def formation_rmse(pos: np.ndarray, pairs: Sequence[Pair] | None, d_ref: DRef, skip: int = 0) -> float:
    """RMSE [m] of the formation error over ticks ``skip..K-1`` and all pairs (NaN if nothing is left)."""
    return _rms(formation_errors(pos, pairs, d_ref)[skip:])


def tracking_errors(pos: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Euclidean tracking errors ``(K, M)`` [m], ``||p_i,k - ref_i,k||``."""
    pos, ref = _as_pos(pos), _as_pos(ref)
    if pos.shape != ref.shape:
        raise ValueError(f"pos {pos.shape} and ref {ref.shape} must have the same shape")
    return np.linalg.norm(pos - ref, axis=-1)


def tracking_rmse(pos: np.ndarray, ref: np.ndarray, skip: int = 0) -> tuple[float, np.ndarray]:
    """Tracking RMSE [m] after ``skip`` ticks: ``(overall over all UAVs and ticks, per UAV (M,))``."""
    e = tracking_errors(pos, ref)[skip:]
    return _rms(e), np.array([_rms(e[:, i]) for i in range(e.shape[1])])


class MinSeparation(NamedTuple):
    value: float  # [m], NaN when there is no pair (M < 2) or no tick
    pair: Pair | None
    tick: int | None


def min_separation_where(pos: np.ndarray) -> MinSeparation:
    """Smallest distance [m] over all pairs and ticks, with the pair and tick index where it occurs.

    Ticks where a distance is NaN (e.g. a UAV without a state yet) are ignored.
    """
    dist, pairs = pair_distances(pos)
    finite = np.isfinite(dist)
    if not finite.any():
        return MinSeparation(float("nan"), None, None)
    k, p = np.unravel_index(np.argmin(np.where(finite, dist, np.inf)), dist.shape)
    return MinSeparation(float(dist[k, p]), pairs[int(p)], int(k))


def min_separation(pos: np.ndarray) -> float:
    """Smallest inter-UAV distance [m] over all pairs and ticks (NaN for M < 2); see :func:`min_separation_where`."""
    return min_separation_where(pos).value


def summarize(samples: Iterable[float] | np.ndarray) -> dict[str, float | int]:
    """``{"min", "median", "mean", "p90", "p99", "max", "n"}`` of the samples (NaNs are dropped, ``n`` counts
    the rest). Empty input gives NaN for every statistic and ``n = 0`` (NaN is written as ``null`` in JSON)."""
    x = np.asarray(list(samples) if not isinstance(samples, np.ndarray) else samples, dtype=float).ravel()
    x = x[~np.isnan(x)]
    if x.size == 0:
        nan = float("nan")
        return {"min": nan, "median": nan, "mean": nan, "p90": nan, "p99": nan, "max": nan, "n": 0}
    p50, p90, p99 = np.percentile(x, [50, 90, 99])
    return {
        "min": float(x.min()),
        "median": float(p50),
        "mean": float(x.mean()),
        "p90": float(p90),
        "p99": float(p99),
        "max": float(x.max()),
        "n": int(x.size),
    }


def run_metrics(
    pos: np.ndarray, ref: np.ndarray, d_ref: DRef | None, pairs: Sequence[Pair] | None = None, skip: int = 0
) -> dict[str, object]:
    """Standard end-of-run metrics (JSON-ready apart from NaN): formation RMSE [m] (NaN without ``d_ref``),
    tracking RMSE overall and per UAV [m], minimum separation [m] with its pair and tick, tick counts."""
    track, per_uav = tracking_rmse(pos, ref, skip)
    sep = min_separation_where(pos)
    form = float("nan") if d_ref is None else formation_rmse(pos, pairs, d_ref, skip)
    return {
        "formation_rmse": form,
        "tracking_rmse": track,
        "tracking_rmse_per_uav": per_uav.tolist(),
        "min_separation": sep.value,
        "min_separation_pair": sep.pair,
        "min_separation_tick": sep.tick,
        "ticks": int(np.asarray(pos).shape[0]),
        "skip": int(skip),
    }


class LiveMetrics:
    """Running metrics for a supervisor, fed one tick at a time.

    ``d_ref`` as in the module docstring (``None``: no formation metric); ``pairs`` the constrained pairs
    (default :func:`constrained_pairs`); ticks before ``skip`` count for min separation only (warm-up).
    """

    def __init__(self, d_ref: DRef | None = None, pairs: Sequence[Pair] | None = None, skip: int = 0) -> None:
        self.pairs: list[Pair] = (
            [] if d_ref is None else (constrained_pairs(d_ref) if pairs is None else list(pairs))
        )
        self._d = d_ref_vector(self.pairs, d_ref) if d_ref is not None else np.zeros(0)
        self.skip = int(skip)
        self.ticks = 0
        self.t = float("nan")
        self._form_now = np.full(len(self.pairs), np.nan)
        self._track_now = np.zeros(0)
        self._sep_now = float("nan")
        self._form_sq = 0.0
        self._form_n = 0
        self._track_sq = 0.0
        self._track_n = 0
        self.min_sep = MinSeparation(float("nan"), None, None)
        self.min_sep_t = float("nan")

    def update(self, t: float, pos: np.ndarray, ref: np.ndarray) -> None:
        """Add one tick: time ``t`` [s], positions ``pos`` ``(M, 3)`` and references ``ref`` ``(M, 3)`` [m]."""
        pos = np.asarray(pos, dtype=float).reshape(-1, 3)
        ref = np.asarray(ref, dtype=float).reshape(-1, 3)
        self.t = float(t)
        if self.pairs:
            self._form_now = pair_distances(pos, self.pairs)[0][0] - self._d
        self._track_now = tracking_errors(pos, ref)[0]
        sep = min_separation_where(pos)
        self._sep_now = sep.value
        if np.isfinite(sep.value) and not sep.value >= self.min_sep.value:
            self.min_sep = MinSeparation(sep.value, sep.pair, self.ticks)
            self.min_sep_t = self.t
        if self.ticks >= self.skip:
            f = self._form_now[np.isfinite(self._form_now)]
            e = self._track_now[np.isfinite(self._track_now)]
            self._form_sq += float(np.sum(f * f))
            self._form_n += f.size
            self._track_sq += float(np.sum(e * e))
            self._track_n += e.size
        self.ticks += 1

    def snapshot(self) -> dict[str, float | int | Pair | None]:
        """Current values [m] (``*_now``: this tick, RMS over pairs / UAVs) and running values since ``skip``."""
        nan = float("nan")
        return {
            "t": self.t,
            "ticks": self.ticks,
            "formation_err_now": _rms(self._form_now),
            "formation_err_max_now": float(np.nanmax(np.abs(self._form_now)))
            if np.isfinite(self._form_now).any()
            else nan,
            "formation_rmse": float(np.sqrt(self._form_sq / self._form_n)) if self._form_n else nan,
            "tracking_err_now": _rms(self._track_now),
            "tracking_err_max_now": float(np.nanmax(self._track_now))
            if np.isfinite(self._track_now).any()
            else nan,
            "tracking_rmse": float(np.sqrt(self._track_sq / self._track_n)) if self._track_n else nan,
            "min_sep_now": self._sep_now,
            "min_sep": self.min_sep.value,
            "min_sep_pair": self.min_sep.pair,
            "min_sep_t": self.min_sep_t,
        }

    def status_line(self) -> str:
        """One console line, e.g. ``t=  12.34s k=617 form 0.032m (rmse 0.041) track 0.120m (rmse 0.110) sep 0.79m (min 0.75m @0-2)``."""
        s = self.snapshot()
        pair = s["min_sep_pair"]
        at = f" @{pair[0]}-{pair[1]}" if isinstance(pair, tuple) else ""
        return (
            f"t={s['t']:8.2f}s k={s['ticks']} form {s['formation_err_now']:.3f}m (rmse {s['formation_rmse']:.3f})"
            f" track {s['tracking_err_now']:.3f}m (rmse {s['tracking_rmse']:.3f})"
            f" sep {s['min_sep_now']:.2f}m (min {s['min_sep']:.2f}m{at})"
        )
