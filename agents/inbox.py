"""``PlanInbox``: the receive path of neighbour plans, shared by the agent process and the in-process runner.

Physically received plans are queued per neighbour in arrival (= sequence) order. At tick time ``t`` the
inbox first *offers* to the link emulator every queued plan stamped at least half a control period earlier
(a plan made in this same tick is never used, so lockstep over the bus and the in-process runner see the
same plans however the processes interleave), then *releases* what the emulator lets through by ``t``.
The newest released plan per neighbour is the one the controller uses; the plans' first samples form the
neighbour's observed history for the predictor.

A plan is turned into arrays once, when it is released (it was validated once, at decode); the neighbour
predictor runs only for a neighbour whose newest plan is stale, and its whole forecast becomes that
neighbour's trajectory over the horizon (held still ``MAX_EXTRAPOLATION_S`` after the last plan).
"""

from __future__ import annotations

from collections import deque

import numpy as np

from bus_schemas import PlanBroadcast
from swarmrt.linkemu import LinkTable
from swarmrt.neighbours import NeighbourInput
from swarmrt.predictor import NeighbourPredictor
from swarmrt.trajectory import Trajectory4D

KIND = "PlanBroadcast"
# plans' first samples kept per neighbour: >= 0.8 s at 20 Hz for the learned predictor's 8 frames at 10 Hz
HISTORY = 24
MAX_EXTRAPOLATION_S = 1.0  # a silent neighbour's predicted position stops moving 1 s after its last plan


class PlanInbox:
    def __init__(self, me: int, neighbours: list[int], links: LinkTable, dt: float) -> None:
        self.me, self.neighbours, self.links, self.dt = me, list(neighbours), links, dt
        self._queue: dict[int, deque[PlanBroadcast]] = {j: deque() for j in self.neighbours}
        self.latest: dict[int, PlanBroadcast] = {}
        self.plans: dict[int, Trajectory4D] = {}  # the newest released plan per neighbour, as arrays
        self.history: dict[int, deque[tuple[float, np.ndarray]]] = {
            j: deque(maxlen=HISTORY) for j in neighbours
        }
        self.max_seq: dict[int, int] = {}
        self.received: dict[int, int] = {j: 0 for j in self.neighbours}
        self.ignored = 0  # plans from UAVs that are not our neighbours, or duplicates
        self.forecasts = 0  # neighbour-ticks flown on the predictor's forecast (stale plan)
        self._links = {j: links.get(str(j), str(me), KIND) for j in self.neighbours}

    def put(self, msg: PlanBroadcast) -> None:
        """A plan arrived from the bus (or the in-process router)."""
        j = msg.uav
        if j not in self._queue or msg.header.seq <= self.max_seq.get(j, -1):
            self.ignored += 1
            return
        self.max_seq[j] = msg.header.seq
        self.received[j] += 1
        self._queue[j].append(msg)

    def has_plans_upto(self, seq: int, among: set[int] | None = None) -> bool:
        """True once every neighbour in ``among`` (default all) sent its plan number ``seq`` (= tick)."""
        return all(self.max_seq.get(j, -1) >= seq for j in (self.neighbours if among is None else among))

    def release(self, t: float) -> None:
        """Pass due plans through the link emulators; keep the newest delivered per neighbour."""
        cutoff = t - 0.5 * self.dt
        for j, q in self._queue.items():
            link = self._links[j]
            while q and q[0].header.stamp <= cutoff:
                m = q.popleft()
                link.offer(m, m.header.stamp, t)
            newest = None
            for m in link.release(t + 1e-9):  # 1 ns: stamp + delay that lands on a tick counts as due
                if j not in self.latest or m.t0 > self.latest[j].t0:
                    self.latest[j] = newest = m
                    self.history[j].append((m.t0, m.pos[0]))
            if newest is not None:
                pos = np.array(newest.pos, dtype=np.float64)
                self.plans[j] = Trajectory4D.uniform(newest.t0, newest.dt, pos, np.array(newest.vel))

    def neighbour_inputs(
        self, t: float, d_ref: np.ndarray, predictor: NeighbourPredictor, stale_after: float
    ) -> list[NeighbourInput]:
        """One :class:`NeighbourInput` per neighbour heard from: its newest plan and, where that plan is
        stale (``t - t0 > stale_after``, the controller's rule), the predictor's forecast from the plans'
        first samples, held still ``MAX_EXTRAPOLATION_S`` after the last one. d_ref (M, M) [m]."""
        out = []
        row = d_ref[self.me]
        for j in self.neighbours:
            plan = self.plans.get(j)
            if plan is None:
                continue
            d = float(row[j])
            nb = NeighbourInput(j, plan, d if d > 0 else None, None, t)
            if t - float(plan.t[0]) > stale_after:
                hist = self.history[j]
                t_hist = np.array([h[0] for h in hist])
                nb.forecast = predictor.forecast(t_hist, np.array([h[1] for h in hist], dtype=float))
                nb.forecast_until = float(t_hist[-1]) + MAX_EXTRAPOLATION_S
                self.forecasts += 1
            out.append(nb)
        return out

    @property
    def dropped_injected(self) -> int:
        """Plans dropped by the link emulators so far, all neighbours."""
        return sum(link.stats.dropped_injected for link in self._links.values())

    def link_stats(self) -> dict[str, dict]:
        """Per incoming link ``"j->me"``: sent (by sequence numbers), received, delivered, injected drops,
        real losses and emulated latency samples [s]."""
        out = {}
        for j in self.neighbours:
            link = self.links.get(str(j), str(self.me), KIND)
            st = link.stats
            sent = self.max_seq.get(j, -1) + 1
            out[f"{j}->{self.me}"] = {
                "sent": sent,
                "received": self.received[j],
                "delivered": st.delivered,
                "dropped_injected": st.dropped_injected,
                "lost_real": sent - self.received[j],
                "latency_s": list(st.latency_s),
            }
        return out
