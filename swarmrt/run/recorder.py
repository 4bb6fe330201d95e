"""The supervisor's record of a run: per-tick arrays, live metrics and the crash-safe ``ticks.csv``.

States arrive per UAV; tick ``k`` becomes a row of ``ticks.csv`` (in tick order, rows ``0, 1, 2, ...`` are
ticks ``0, 1, 2, ...``) once every UAV's state for it is in, or once a state ``GAP_S`` of sim time newer has
arrived (the missing ones are lost: their positions are written as NaN, and the tick does not count as
recorded). Rows are appended to the file and flushed by :meth:`Recorder.flush` (the supervisor calls it
every ``supervisor.flush_every_s`` of wall time or of sim time, whichever comes first), so a killed
supervisor leaves every row up to its last flush.

Opened on a run folder that already has a ``ticks.csv`` (a restarted supervisor, same ``--out``), the
recorder reads it back (a half-written last line dropped), feeds its rows to the live metrics and appends
after them: the metrics of the resumed run cover every tick. Ticks that passed while no supervisor ran
become NaN rows once newer states arrive.

Wall time beside sim time: the last column, ``wall_unix``, is the supervisor host's wall clock [Unix s] when
the tick's first state reached it (NaN: no state came), and :meth:`Recorder.wall_clock` compares the two
clocks over the run (``metrics.json``'s ``wall_clock``).
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from swarmrt.config import RunConfig
from swarmrt.metrics import LiveMetrics
from swarmrt.run.report import SKIP_S, formation_metrics
from swarmrt.run.runlog import TICKS_CSV, TicksAppender, read_ticks_csv
from swarmrt.scenarios import Scenario

log = logging.getLogger(__name__)
WALL_COLUMN = "wall_unix"
"""The extra ``ticks.csv`` column of the supervisor's wall clock when the tick's first state arrived."""
GAP_S = 0.5
"""A tick is given up on (written with NaN for its missing states) once a state this much newer arrived."""


class Recorder:
    """``pos`` (K+1, M, 3) [m] and ``t`` (K+1,) [s] by tick (NaN: not arrived), ``live`` metrics of the ticks
    written so far, ``next_k`` the first tick not yet written, ``resumed`` rows read back at start."""

    def __init__(self, cfg: RunConfig, out: Path, scenario: Scenario | None = None) -> None:
        self.cfg, self.out = cfg, Path(out)
        self.scenario = scenario if scenario is not None else cfg.build_scenario()
        self.M, self.K, self.dt = self.scenario.n_uav, cfg.steps, cfg.nmpc.dt
        self.pos = np.full((self.K + 1, self.M, 3), np.nan)
        self.t = np.full(self.K + 1, np.nan)
        self.wall = np.full(self.K + 1, np.nan)  # [Unix s] the tick's first state reached the supervisor
        self.d_ref = self.scenario.reference.d_ref()
        self.live = LiveMetrics(self.d_ref, skip=int(round(SKIP_S / self.dt)))
        self.next_k, self.newest_k = 0, -1
        self._gap = max(1, int(round(GAP_S / self.dt)))
        self._anchor: tuple[int, float] | None = None  # a (k, t) seen, to date ticks nobody saw
        self.out.mkdir(parents=True, exist_ok=True)
        self.resumed = self._resume()
        self.appender = TicksAppender(self.out / TICKS_CSV, self.M, extra=(WALL_COLUMN,))
        if self.appender.rows_on_disk != self.resumed:
            raise RuntimeError(f"{self.out / TICKS_CSV}: changed while it was being read")

    def _resume(self) -> int:
        path = self.out / TICKS_CSV
        if not path.is_file() or path.stat().st_size == 0:
            return 0
        try:
            old = read_ticks_csv(path, partial=True)
        except ValueError:
            return 0  # a header-only or foreign file: the appender checks the header and says which
        n = min(old.t.shape[0], self.K + 1)
        if old.pos.shape[1] != self.M:
            return 0  # the appender refuses it with the reason
        self.pos[:n], self.t[:n] = old.pos[:n], old.t[:n]
        if WALL_COLUMN in old.extra:
            self.wall[:n] = old.extra[WALL_COLUMN][:n]
        for k in range(n):
            if np.isfinite(self.t[k]):
                self._anchor = self._anchor or (k, float(self.t[k]))
                self.live.update(self.t[k], self.pos[k], old.ref[k])
        self.next_k, self.newest_k = n, n - 1
        log.info(
            "resuming into %s: %d ticks already recorded (%d partial line(s) dropped)",
            path,
            n,
            old.dropped_rows,
        )
        return n

    def add(self, k: int, uav: int, t: float, pos, wall: float = np.nan) -> None:
        """One state: tick ``k``, UAV ``uav``, sim time ``t`` [s], position (3,) [m], arrived at wall clock
        ``wall`` [Unix s]; out-of-range ones and ticks already written are ignored."""
        if not (self.next_k <= k <= self.K and 0 <= uav < self.M):
            return
        self.pos[k, uav], self.t[k] = pos, t
        if not wall >= self.wall[k]:  # the first (NaN compares False)
            self.wall[k] = wall
        self.newest_k = max(self.newest_k, k)
        if self._anchor is None:
            self._anchor = (k, float(t))

    def ref(self, times: np.ndarray) -> np.ndarray:
        """Reference positions (len(times), M, 3) [m]."""
        return self.scenario.reference.ref_all(np.asarray(times, dtype=float))[0]

    def advance(self, final: bool = False) -> int:
        """Write the ticks that are complete or given up on (``final``: every tick up to the newest that
        arrived); returns how many rows were added."""
        n = 0
        while self.next_k <= min(self.newest_k, self.K):
            k = self.next_k
            if not (np.all(np.isfinite(self.pos[k])) or final or self.newest_k >= k + self._gap):
                break
            if not np.isfinite(self.t[k]) and self._anchor is not None:
                self.t[k] = self._anchor[1] + (k - self._anchor[0]) * self.dt
            ref = self.ref(np.array([self.t[k]]))[0]
            if np.isfinite(self.pos[k]).any():
                self.live.update(self.t[k], self.pos[k], ref)
            self.appender.append(self.t[k], self.pos[k], ref, (self.wall[k],))
            self.next_k += 1
            n += 1
        return n

    def flush(self, sync: bool = True) -> int:
        """Write the buffered rows to ``ticks.csv`` (and fsync with ``sync``); returns how many."""
        return self.appender.flush(sync)

    def close(self) -> None:
        self.appender.close()

    @property
    def complete(self) -> np.ndarray:
        """(K+1,) bool: ticks with every UAV's state."""
        return np.all(np.isfinite(self.pos), axis=(1, 2))

    @property
    def partial_ticks(self) -> int:
        """Written ticks with some but not all states."""
        written = self.pos[: self.next_k]
        some = np.isfinite(written).any(axis=(1, 2))
        return int(np.sum(some & ~self.complete[: self.next_k]))

    def gaps(self, min_ticks: int = 2) -> list[list[float]]:
        """Runs of at least ``min_ticks`` missing ticks before the newest complete one, as ``[t_from, t_to]``
        [s] (the first and last missing tick's time): e.g. a network outage that hid every state."""
        done = self.complete[: self.next_k]
        idx = np.nonzero(done)[0]
        if not len(idx):
            return []
        edges = np.diff(np.concatenate([[0], (~done[: idx[-1]]).astype(np.int8), [0]]))
        starts, ends = (
            np.nonzero(edges == 1)[0],
            np.nonzero(edges == -1)[0] - 1,
        )  # first and last missing tick
        keep = ends - starts + 1 >= min_ticks
        return [
            [round(a * self.dt, 6), round(b * self.dt, 6)]
            for a, b in zip(starts[keep], ends[keep], strict=True)
        ]

    def wall_clock(self) -> dict:
        """``metrics.json``'s ``wall_clock``: the first and last written tick's wall clock [Unix s] and sim
        time [s], both spans and ``lag_s`` = wall span - sim span (> 0: the run fell behind real time)."""
        w, t = self.wall[: self.next_k], self.t[: self.next_k]
        ok = np.nonzero(np.isfinite(w) & np.isfinite(t))[0]
        if not len(ok):
            return {"first_unix": None, "last_unix": None, "sim_s": None, "wall_s": None, "lag_s": None}
        a, b = ok[0], ok[-1]
        sim_s, wall_s = float(t[b] - t[a]), float(w[b] - w[a])
        return {"first_unix": float(w[a]), "last_unix": float(w[b]), "sim_s": sim_s, "wall_s": wall_s,
                "lag_s": wall_s - sim_s}  # fmt: skip

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``t`` (K',), ``pos`` and ``ref`` (K', M, 3) of the complete ticks (what the metrics are over)."""
        ok = self.complete
        t = self.t[ok]
        return t, self.pos[ok], self.ref(t)

    def form_metrics(self) -> dict:
        """:func:`swarmrt.run.report.formation_metrics` over the complete ticks."""
        t, pos, ref = self.arrays()
        return formation_metrics(t, pos, ref, self.d_ref, self.dt)
