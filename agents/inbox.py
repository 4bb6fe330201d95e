"""``PlanInbox``: the receive path of neighbour plans, shared by the agent process and the in-process runner.

Physically received plans are queued per neighbour in arrival (= sequence) order. At tick time ``t`` the
inbox first *offers* to the link emulator every queued plan stamped at least half a control period earlier
(a plan made in this same tick is never used, so lockstep over the bus and the in-process runner see the
same plans however the processes interleave), then *releases* what the emulator lets through by ``t``.
The newest released plan per neighbour is the one the controller uses; the plans' first samples form the
neighbour's observed history for the predictor.

A plan is turned into arrays once, when it is released (it was validated once, at decode). A *silent*
neighbour, whose newest plan no longer covers the horizon (:func:`swarmrt.neighbours.needs_forecast`), is
flown, for ``SILENT_STOP_S`` after its newest plan, on its **formation slot** offset by the deviation from it
at which that plan started (``slot_ticks``), when that deviation was within ``FORMATION_GATE_M``: a silent
neighbour whose agent is alive and commanding flies its mission, and one that stopped is told by its
liveliness or ``commanding`` token (the agent's ``gone``, held where it stopped). Before, it flew the
neighbour predictor's forecast held still 1 s after its newest plan, a ghost standing in the path: a trailing
UAV dodged it by up to 0.68 m and two blind UAVs of a swap crept toward each other's ghosts (circle under
Gilbert-Elliott bursts 0.14 m formation RMSE, swap 0.477 m minimum separation; now 0.004 m and 0.546 m;
circle at 80 % loss, 500 ms: 0.058 -> 0.004 m; ``swarmrt eval faults --only circle swap bursts``). The risk, where
no token tells: a stopped neighbour not known to be gone is flown on its slot for up to ``SILENT_STOP_S``; on
the killed-agent protocol of docs/BENCHMARKS.md ("Silent neighbours") the worst pass stayed 0.792 m without
the token and 0.85 m with it, as before (the others meet the stopped UAV a loop later). A straggler (deviation above the gate) still flies the predictor's forecast (the predictor runs
only then), held still ``MAX_EXTRAPOLATION_S`` after its newest plan, and gives no formation term even with
fresh plans (``stray_ticks``; following one pulled the others' formation to 0.10 m RMSE over real 40 % drop).
Silent for ``SILENT_STOP_S``, any neighbour is held at its last known position (the first sample of its newest
plan): a vehicle that stops commanding is held where it was by its flight controller. A neighbour never heard
from (no plan released yet) is given its assumed trajectory (the agent passes its formation slot) and counted.

Which arrived plans are admitted (at each :meth:`PlanInbox.release`), per neighbour j:

* Sequence numbers are ordered per sender **epoch** (``header.epoch``, the sender's session id): a duplicate
  or older ``seq`` of the current epoch is ignored. Within an epoch a plan's ``seq`` (its tick) may not run
  ahead of its ``t0`` by more than ``SEQ_SLACK`` ticks, so a forged huge ``seq`` cannot blind the receiver.
* A plan from another epoch is held as a *candidate*; the candidate epoch replaces the current one once
  ``CONFIRM`` of its plans came in a row with no plan of the current epoch between them ("neighbour j
  restarted"; its sequence starts afresh). Until then its plans are not used and are counted
  (``epoch_ignored``), and a plan of the current epoch drops the candidate. So one forged plan from a new
  epoch (whatever its ``seq``) is never used and never stops the real neighbour; a restarted sender is used
  from its second plan; an older epoch that keeps sending takes over again the same way.
* A plan whose ``t0`` or stamp lies more than ``FUTURE_TICKS`` control periods in the future of the receiver's
  clock is rejected and counted (``implausible``).

``put`` only keeps arrivals in order; :meth:`PlanInbox.release` admits them by these rules on the clock of
the tick (a receiver that stalled would otherwise judge fresh plans by the time of its last tick).

This needs no authentication and stops single forged messages; a sender that keeps forging at twice the real
rate can still win, which only authenticated identities (the bus's next step) prevent.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable, Collection

import numpy as np

from bus_schemas import PlanBroadcast
from swarmrt.linkemu import LinkTable
from swarmrt.neighbours import NeighbourInput, needs_forecast
from swarmrt.predictor import NeighbourPredictor
from swarmrt.trajectory import Trajectory4D

KIND = "PlanBroadcast"
# plans' first samples kept per neighbour: >= 0.8 s at 20 Hz for the learned predictor's 8 frames at 10 Hz
HISTORY = 24
FORMATION_GATE_M = 1.0  # newest plan starting farther than this from its slot: a straggler [m]
MAX_EXTRAPOLATION_S = 1.0  # a silent neighbour's predicted position stops moving 1 s after its newest plan
SILENT_STOP_S = 3.0  # silent this long after its newest plan's t0, a neighbour is held where it was then [s]
CONFIRM = 2  # plans in a row from a new epoch before it replaces the current one
SEQ_SLACK = 2  # ticks a plan's seq may run ahead of its t0 within one epoch
FUTURE_TICKS = 3  # a plan stamped more than this many control periods ahead of our clock is implausible
ARRIVED = 256  # plans kept per neighbour between two ticks (the bus subscription's capacity)
log = logging.getLogger(__name__)

Assumed = Callable[[int, np.ndarray], np.ndarray]
"""``assumed(j, times (K,)) -> (K, 6)``: where neighbour j should be (pos, vel) while never heard from."""


class _Epoch:
    """Order state of one sender epoch: its id, the largest seq and its plan's t0 seen, pending plans."""

    __slots__ = ("epoch", "seq", "t0", "plans")

    def __init__(self, msg: PlanBroadcast) -> None:
        self.epoch, self.seq, self.t0 = msg.header.epoch, msg.header.seq, msg.t0
        self.plans = [msg]


class PlanInbox:
    def __init__(self, me: int, neighbours: list[int], links: LinkTable, dt: float) -> None:
        self.me, self.neighbours, self.links, self.dt = me, list(neighbours), links, dt
        self._queue: dict[int, deque[PlanBroadcast]] = {j: deque() for j in self.neighbours}
        self.latest: dict[int, PlanBroadcast] = {}
        self.plans: dict[int, Trajectory4D] = {}  # the newest released plan per neighbour, as arrays
        self.history: dict[int, deque[tuple[float, np.ndarray]]] = {
            j: deque(maxlen=HISTORY) for j in neighbours
        }
        self._cur: dict[int, _Epoch] = {}  # the accepted epoch per neighbour
        self._cand: dict[int, _Epoch] = {}  # a candidate epoch per neighbour
        self._sent_before: dict[int, int] = {j: 0 for j in self.neighbours}  # plans of replaced epochs
        self._arrived: dict[int, deque[PlanBroadcast]] = {j: deque(maxlen=ARRIVED) for j in self.neighbours}
        self.received: dict[int, int] = {j: 0 for j in self.neighbours}
        self.ignored = 0  # plans from UAVs that are not our neighbours, duplicates, or pushed out by a flood
        self.epoch_ignored = 0  # plans of another epoch than the accepted one (old, forged, unconfirmed)
        self.implausible = 0  # plans from the future of our clock, or whose seq runs ahead of their t0
        self.restarts: dict[int, int] = {j: 0 for j in self.neighbours}  # epoch changes after the first
        self.forecasts = 0  # neighbour-ticks flown on the predictor's forecast (silent neighbour)
        self.slot_ticks = 0  # neighbour-ticks flown on its formation slot (silent, was in formation)
        self.stray_ticks = 0  # neighbour-ticks whose newest plan was off its slot (no formation term)
        self.gone_ticks = 0  # neighbour-ticks avoided held where a dead neighbour's vehicle stopped
        self.silent_ticks = 0  # neighbour-ticks of a silent neighbour (newest plan past its end)
        self.unheard_ticks = 0  # neighbour-ticks flown without any plan of that neighbour
        self._links = {j: links.get(str(j), str(me), KIND) for j in self.neighbours}

    # ------------------------------------------------------------------ receive
    def put(self, msg: PlanBroadcast) -> None:
        """A plan arrived from the bus (or the in-process router): kept in arrival order until the next
        :meth:`release`, which admits it on the receiver's clock of that tick."""
        if msg.uav not in self._queue:
            self.ignored += 1
            return
        arrived = self._arrived[msg.uav]
        self.ignored += len(arrived) == ARRIVED  # a flood: the oldest is pushed out
        arrived.append(msg)

    def _admit(self, j: int, msg: PlanBroadcast, now: float) -> None:
        """The acceptance rules of the module docstring for one arrived plan of neighbour j at tick time now."""
        if self._from_future(msg, now):
            self.implausible += 1
            return
        cur, e, seq = self._cur.get(j), msg.header.epoch, msg.header.seq
        if cur is None:  # the first plan heard from j
            self._cur[j] = _Epoch(msg)
            self._accept(j, msg)
        elif e == cur.epoch:
            if seq <= cur.seq:
                self.ignored += 1
            elif seq - cur.seq > (msg.t0 - cur.t0) / self.dt + SEQ_SLACK:
                self.implausible += 1
            else:
                cur.seq, cur.t0 = seq, msg.t0
                self._cand.pop(j, None)  # the current epoch is alive: a pending candidate is dropped
                self._accept(j, msg)
        else:
            cand = self._cand.get(j)
            if cand is None or cand.epoch != e:
                self._cand[j] = cand = _Epoch(msg)
            elif seq > cand.seq:
                cand.seq, cand.t0 = seq, msg.t0
                cand.plans.append(msg)
            else:
                self.ignored += 1
                return
            if len(cand.plans) < CONFIRM:
                self.epoch_ignored += 1
                return
            log.warning("uav%d: neighbour %d restarted (epoch %x -> %x, seq from %d)", self.me, j,
                        cur.epoch, e, cand.plans[0].header.seq)  # fmt: skip
            self._sent_before[j] += cur.seq + 1
            self.restarts[j] += 1
            del self._cand[j]
            self._cur[j] = cand
            self.epoch_ignored -= len(cand.plans) - 1  # counted while pending, used now
            for m in cand.plans:
                self._accept(j, m)
            cand.plans = []

    def _accept(self, j: int, msg: PlanBroadcast) -> None:
        self.received[j] += 1
        self._queue[j].append(msg)

    def _from_future(self, msg: PlanBroadcast, now: float) -> bool:
        limit = now + FUTURE_TICKS * self.dt
        return msg.t0 > limit or msg.header.stamp > limit

    def has_plans_upto(self, seq: int, among: set[int] | None = None) -> bool:
        """True once every neighbour in ``among`` (default all) sent its plan number ``seq`` (= tick): arrived,
        or admitted in its accepted or candidate epoch (a restarted neighbour is not waited for in vain)."""
        return all(self._max_seq(j) >= seq for j in (self.neighbours if among is None else among))

    def _max_seq(self, j: int) -> int:
        cur, cand = self._cur.get(j), self._cand.get(j)
        seq = max(-1 if cur is None else cur.seq, -1 if cand is None else cand.seq)
        return max([seq] + [m.header.seq for m in self._arrived[j]])

    def release(self, t: float) -> None:
        """Admit what arrived, pass due plans through the link emulators, keep the newest delivered per
        neighbour."""
        cutoff = t - 0.5 * self.dt
        for j, q in self._queue.items():
            arrived = self._arrived[j]
            while arrived:
                self._admit(j, arrived.popleft(), t)
            link = self._links[j]
            if q:  # in arrival order; a plan stamped later (<= FUTURE_TICKS ahead) never holds back another
                due = [m for m in q if m.header.stamp <= cutoff]
                if len(due) < len(q):
                    self._queue[j] = q = deque(m for m in q if m.header.stamp > cutoff)
                else:
                    q.clear()
                for m in due:
                    link.offer(m, m.header.stamp, t)
            newest = None
            for m in link.release(t + 1e-9):  # 1 ns: stamp + delay that lands on a tick counts as due
                if j not in self.latest or m.t0 > self.latest[j].t0:
                    self.latest[j] = newest = m
                    self.history[j].append((m.t0, m.pos[0]))
            if newest is not None:
                if j not in self.plans:
                    log.debug("uav%d: first plan of neighbour %d at t=%.2f s", self.me, j, t)
                pos = np.array(newest.pos, dtype=np.float64)
                self.plans[j] = Trajectory4D.uniform(newest.t0, newest.dt, pos, np.array(newest.vel))

    # ------------------------------------------------------------------ use
    def neighbour_inputs(
        self,
        t: float,
        d_ref: np.ndarray,
        predictor: NeighbourPredictor,
        stale_after: float,
        assumed: Assumed | None = None,
        grid: np.ndarray | None = None,
        gone: Collection[int] = (),
    ) -> list[NeighbourInput]:
        """One :class:`NeighbourInput` per neighbour: its newest plan and, where that plan no longer covers
        the horizon (:func:`~swarmrt.neighbours.needs_forecast`, the controller's rule), the predictor's
        forecast from the plans' first samples, held still ``MAX_EXTRAPOLATION_S`` after the newest one, or,
        silent ``SILENT_STOP_S``, its last known position. A
        neighbour never heard from gets ``assumed(j, grid)`` (pos, vel) on ``grid`` (N+1,) = t + k dt as its
        assumed trajectory (left out without ``assumed``) and is counted in ``unheard_ticks``. d_ref (M, M) [m].

        A neighbour in ``gone`` (its agent's liveliness token vanished) is avoided held where its vehicle's
        failsafe stops it: its newest plan one tick after that plan's start (its last command was for the plan's
        first tick; the hold engages on the next), with the stale margin. Flying it on its late plan or the
        predictor's forecast, as for a neighbour that is only silent, let the others run into the stopped UAV:
        min separation 0.14-0.38 m in 4 of 13 kill times (2-14 s) on the demo circle in-process; 0.83 m or more
        with this rule, told one tick after the kill."""
        out = []
        row = d_ref[self.me]
        for j in self.neighbours:
            plan = self.plans.get(j)
            d = float(row[j])
            nb = NeighbourInput(j, plan, d if d > 0 else None, None, t)
            dev = None  # (3,) [m] where the newest plan started, relative to j's formation slot then
            if plan is not None and assumed is not None:
                t0 = float(plan.t[0])
                dev = plan.pos[0] - assumed(j, np.array([t0]))[0, :3]
                nb.in_formation = bool(np.linalg.norm(dev) <= FORMATION_GATE_M)
                self.stray_ticks += not nb.in_formation
            if plan is not None and j in gone:
                t_stop = min(float(plan.t[0]) + self.dt, float(plan.t[-1]))
                nb.plan, nb.last_t, nb.last_pos = None, t_stop, plan.sample(np.array([t_stop]))[0]
                self.gone_ticks += 1
            elif plan is None:
                self.unheard_ticks += 1
                if assumed is None or grid is None:
                    continue
                x = assumed(j, grid)
                nb.assumed = Trajectory4D.uniform(float(grid[0]), self.dt, x[:, :3], x[:, 3:6])
            elif needs_forecast(plan, t, stale_after):
                hist = self.history[j]
                self.silent_ticks += 1
                if t - hist[-1][0] >= SILENT_STOP_S:
                    nb.last_t, nb.last_pos = hist[-1][0], np.asarray(hist[-1][1], dtype=float)
                elif nb.in_formation and dev is not None and grid is not None:
                    x = assumed(j, grid)
                    nb.slot = Trajectory4D.uniform(float(grid[0]), self.dt, x[:, :3] + dev, x[:, 3:6])
                    self.slot_ticks += 1
                else:
                    t_hist = np.array([h[0] for h in hist])
                    nb.forecast = predictor.forecast(t_hist, np.array([h[1] for h in hist], dtype=float))
                    nb.forecast_until = float(t_hist[-1]) + MAX_EXTRAPOLATION_S
                    self.forecasts += 1
            out.append(nb)
        return out

    # ------------------------------------------------------------------ counters
    @property
    def never_heard(self) -> list[int]:
        """Neighbours not one plan of which was released to the controller so far."""
        return [j for j in self.neighbours if j not in self.plans]

    @property
    def dropped_injected(self) -> int:
        """Plans dropped by the link emulators so far, all neighbours."""
        return sum(link.stats.dropped_injected for link in self._links.values())

    def link_stats(self) -> dict[str, dict]:
        """Per incoming link ``"j->me"``: sent (by sequence numbers: the accepted epoch's, plus those of the
        epochs it replaced), received, delivered, injected drops, real losses and emulated latency samples [s]."""
        out = {}
        for j in self.neighbours:
            link = self.links.get(str(j), str(self.me), KIND)
            st = link.stats
            cur = self._cur.get(j)
            sent = self._sent_before[j] + (0 if cur is None else cur.seq + 1)
            out[f"{j}->{self.me}"] = {
                "sent": sent,
                "received": self.received[j],
                "delivered": st.delivered,
                "dropped_injected": st.dropped_injected,
                "lost_real": sent - self.received[j],
                "latency_s": list(st.latency_s),
            }
        return out
