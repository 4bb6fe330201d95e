"""``FormationReference``: per-UAV references = centre trajectory + per-UAV offsets, slot swaps applied."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from swarmrt.scenarios.paths import CentreTrajectory, _t
from swarmrt.scenarios.swaps import Swap


@dataclass(frozen=True, eq=False)
class FormationReference:
    """Per-UAV references from ``centre`` plus ``offsets`` (M, 3); ``swap``: Swap(s) or (i, j, t_start, dur)."""

    centre: CentreTrajectory
    offsets: np.ndarray
    swap: Swap | tuple | Sequence[Swap | tuple] | None = None
    swaps: tuple[Swap, ...] = field(init=False)
    _group: tuple[np.ndarray, ...] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        off = np.array(self.offsets, dtype=float)
        if off.ndim != 2 or off.shape[1] != 3:
            raise ValueError(f"FormationReference.offsets must be (M, 3), got {off.shape}")
        raw = [] if self.swap is None else self.swap
        single = isinstance(raw, Swap) or (isinstance(raw, tuple) and raw and np.isscalar(raw[0]))
        swaps = tuple(s if isinstance(s, Swap) else Swap(*s) for s in ([raw] if single else raw))
        for s in swaps:
            if not (0 <= s.i < off.shape[0] and 0 <= s.j < off.shape[0] and s.i != s.j and s.duration > 0):
                raise ValueError(f"invalid swap {s} for {off.shape[0]} UAVs")
        object.__setattr__(self, "offsets", off)
        object.__setattr__(self, "swaps", tuple(sorted(swaps, key=lambda s: s.t_start)))
        # the UAVs whose slots mix with i's through swaps (i alone without swaps): one UAV's reference needs
        # only these columns, so an agent's reference costs the same in a swarm of 3 or of 30
        group = [{i} for i in range(off.shape[0])]
        for sw in self.swaps:
            merged = group[sw.i] | group[sw.j]
            for u in merged:
                group[u] = merged
        object.__setattr__(self, "_group", tuple(np.array(sorted(g)) for g in group))

    @property
    def n_uav(self) -> int:
        return self.offsets.shape[0]

    def slot_offsets(
        self, t: np.ndarray, cols: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Offsets and their first two derivatives, each (K, M, 3), swaps applied in start order; with
        ``cols`` (a union of swap groups) only those UAVs, each (K, len(cols), 3)."""
        t = _t(t)
        base = self.offsets if cols is None else self.offsets[cols]
        o = np.broadcast_to(base, (t.size, *base.shape)).copy()
        do, ddo = np.zeros_like(o), np.zeros_like(o)
        where = None if cols is None else {int(u): c for c, u in enumerate(cols)}
        for sw in self.swaps:
            if where is None:
                i, j = sw.i, sw.j
            elif sw.i in where:
                i, j = where[sw.i], where[sw.j]
            else:
                continue
            s, ds, dds = (x[:, None] for x in sw.blend(t))
            # new_i = o_i + s (o_j - o_i), new_j = o_j - s (o_j - o_i), differentiated twice
            d0, d1, d2 = (a[:, j] - a[:, i] for a in (o, do, ddo))
            for a, step in ((o, s * d0), (do, s * d1 + ds * d0), (ddo, s * d2 + 2 * ds * d1 + dds * d0)):
                a[:, i] += step
                a[:, j] -= step
        return o, do, ddo

    def ref_all(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Positions, velocities, accelerations of every UAV's reference, each (K, M, 3)."""
        cp, cv, ca = self.centre(_t(t))
        o, do, ddo = self.slot_offsets(t)
        return cp[:, None] + o, cv[:, None] + do, ca[:, None] + ddo

    def ref(self, i: int, t: np.ndarray) -> np.ndarray:
        """UAV ``i`` reference (K, 6) = (pos [m], vel [m/s]) at times ``t`` (K,)."""
        p, v, _ = self._ref_one(i, t)
        return np.concatenate([p, v], axis=1)

    def acc(self, i: int, t: np.ndarray) -> np.ndarray:
        """UAV ``i`` reference acceleration (K, 3) [m/s^2]."""
        return self._ref_one(i, t)[2]

    def _ref_one(self, i: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position, velocity, acceleration (K, 3) of UAV ``i``'s reference: its swap group's columns only."""
        cols = self._group[i]
        cp, cv, ca = self.centre(_t(t))
        if cols.size == 1:
            return cp + self.offsets[i], cv, ca  # a fixed slot: the offset is constant
        o, do, ddo = self.slot_offsets(t, cols)
        c = int(np.searchsorted(cols, i))
        return cp + o[:, c], cv + do[:, c], ca + ddo[:, c]

    def x0(self, t0: float = 0.0) -> np.ndarray:
        """States (M, 6) on the reference at ``t0`` (a consistent initial condition)."""
        p, v, _ = self.ref_all(np.array([t0]))
        return np.concatenate([p[0], v[0]], axis=1)

    def d_ref(self, t: float | None = None) -> np.ndarray:
        """Pairwise reference distances (M, M) [m] at ``t`` (None: base offsets, the formation's d_ref_ij)."""
        o = self.offsets if t is None else self.slot_offsets(np.array([t]))[0][0]
        return np.linalg.norm(o[:, None] - o[None, :], axis=-1)
