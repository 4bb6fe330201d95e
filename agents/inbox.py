"""``PlanInbox``: the receive path of neighbour plans, shared by the agent process and the in-process runner.

Physically received plans are queued per neighbour in arrival (= sequence) order. At tick time ``t`` the
inbox first *offers* to the link emulator every queued plan stamped at least half a control period earlier
(a plan made in this same tick is never used, so lockstep over the bus and the in-process runner see the
same plans however the processes interleave), then *releases* what the emulator lets through by ``t``.
The newest released plan per neighbour is the one the controller uses; the plans' first samples form the
neighbour's observed history for the predictor.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from bus_schemas import PlanBroadcast
from swarmrt.linkemu import LinkTable
from swarmrt.neighbours import NeighbourInput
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
        self.history: dict[int, deque[tuple[float, np.ndarray]]] = {
            j: deque(maxlen=HISTORY) for j in neighbours
        }
        self.max_seq: dict[int, int] = {}
        self.received: dict[int, int] = {j: 0 for j in self.neighbours}
        self.ignored = 0  # plans from UAVs that are not our neighbours, or duplicates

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
            link = self.links.get(str(j), str(self.me), KIND)
            while q and q[0].header.stamp <= cutoff:
                m = q.popleft()
                link.offer(m, m.header.stamp, t)
            for m in link.release(t + 1e-9):  # 1 ns: stamp + delay that lands on a tick counts as due
                if j not in self.latest or m.t0 > self.latest[j].t0:
                    self.latest[j] = m
                    self.history[j].append((m.t0, np.asarray(m.pos[0], dtype=float)))

    def neighbour_inputs(self, t: float, d_ref: np.ndarray, predictor) -> list[NeighbourInput]:
        """One :class:`NeighbourInput` per neighbour heard from: its latest plan and, as last known
        position, the predictor's forecast at ``t`` from the plans' first samples (extrapolated at most
        ``MAX_EXTRAPOLATION_S`` past the last one)."""
        out = []
        for j in self.neighbours:
            m = self.latest.get(j)
            if m is None:
                continue
            tt, pos, vel = m.to_arrays()
            hist = self.history[j]
            t_hist = np.array([h[0] for h in hist])
            t_query = min(t, t_hist[-1] + MAX_EXTRAPOLATION_S)
            last = predictor.predict(t_hist, np.stack([h[1] for h in hist]), np.array([t_query]))[0]
            d = float(d_ref[self.me, j])
            out.append(NeighbourInput(j, Trajectory4D(tt, pos, vel), d if d > 0 else None, last, t))
        return out

    @property
    def dropped_injected(self) -> int:
        """Plans dropped by the link emulators so far, all neighbours."""
        return sum(self.links.get(str(j), str(self.me), KIND).stats.dropped_injected for j in self.neighbours)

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
