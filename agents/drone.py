"""``DroneAgent``: one UAV's brain, without any I/O. The process wrapper (:mod:`agents.process`) and the
in-process runner (:mod:`swarmrt.run.inprocess`) both call ``tick(state)`` once per control period with the
vehicle's :class:`~agents.vehicle.VehicleState` and send the returned :class:`~agents.vehicle.Setpoint` to the
vehicle (:mod:`agents.vehicle`: the simulator, or an autopilot).

One tick: own state -> neighbours' newest plans (time-aligned by the controller, late ones for the part they
cover; the predictor's forecast or the last known position for a silent one) -> residual forecast -> NMPC step -> Setpoint + own time-stamped plan. Neighbours are the
``agent.max_neighbours`` nearest UAVs in the formation layout, fixed at start, so the cost of a tick
depends on the neighbour count, not on the swarm size.

Reference (``agent.reference``): ``scenario`` (default) flies the scenario's reference; ``predicted`` makes every
UAV but ``agent.leader`` a follower of a leader whose future it does not know: from the leader's observed track
(the first samples of its plans) ``agent.reference_predictor`` predicts 12 frames, and the PCHIP curve through
the key points 3/6/9/12 (:class:`swarmrt.predictor.neighbour.LeaderReference`), offset by the follower's slot,
is its reference; in its NMPC the leader's plan is replaced by that curve. The leader flies its own path with
separation only (no formation terms).

Modes: ``fly`` tracks the reference; ``hold`` and ``estop`` (latched) hover at the position where
they were entered; ``land`` descends at 0.5 m/s from there to z = 0. A neighbour never heard from (no plan of
it released yet) is avoided at its formation slot; one still unheard ``HEAR_WITHIN_S`` after the first tick
switches a flying agent to ``hold`` until every neighbour was heard from once (then back to ``fly``).
"""

from __future__ import annotations

import logging
import sys
import time
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np

from agents.inbox import PlanInbox
from agents.residual_feed import ResidualFeed
from agents.vehicle import Setpoint, VehicleState
from bus_schemas import Header, PlanBroadcast, new_epoch
from swarmrt.config import RunConfig
from swarmrt.dynamics import PointMassParams
from swarmrt.linkemu import LinkTable
from swarmrt.neighbours import NeighbourInput, covers
from swarmrt.nmpc import NmpcController, NmpcResult
from swarmrt.predictor import make_predictor
from swarmrt.predictor.methods import CKPT_DIR
from swarmrt.residual import ZeroResidual, make_residual
from swarmrt.scenarios import Scenario

LAND_SPEED = 0.5  # [m/s]
HEAR_WITHIN_S = 2.0  # a neighbour not heard from this long after the first tick holds the agent [s]
_SOURCES = {  # AlignedNeighbour.source, in the logs
    "late": "their late plans",
    "forecast": "the predictor's forecast",
    "slot": "their formation slots (silent)",
    "last": "their last position",
    "assumed": "their formation slots (never heard from)",
}
log = logging.getLogger(__name__)


def formation_neighbours(offsets: np.ndarray, me: int, k: int | None) -> list[int]:
    """The ``k`` UAVs nearest to ``me`` in the layout ``offsets`` (M, 3) (all others when k is None)."""
    d = np.linalg.norm(offsets - offsets[me], axis=1)
    order = [int(j) for j in np.argsort(d, kind="stable") if j != me]
    return order if k is None else order[:k]


def warm_up(model, hover_n: float, calls: int = 3) -> None:
    """A few forecasts on a hover condition before the first tick (tracing, allocator warm-up)."""
    hist = np.zeros((1, model.history, 15))
    hist[..., 2], hist[..., 11] = 2.0, hover_n
    plan = np.zeros((1, model.horizon, 6))
    plan[..., 2] = 2.0
    for _ in range(calls):
        model.forecast(hist, plan)


@dataclass
class TickOutput:
    setpoint: Setpoint
    plan: PlanBroadcast | None
    result: NmpcResult
    tick_ms: float


class DroneAgent:
    def __init__(
        self, uav: int, cfg: RunConfig, scenario: Scenario | None = None, links: LinkTable | None = None
    ) -> None:
        self.uav, self.cfg = uav, cfg
        self.scenario = scenario or cfg.build_scenario()
        ref = self.scenario.reference
        if not 0 <= uav < ref.n_uav:
            raise ValueError(f"uav id {uav} is not in the scenario's {ref.n_uav} UAVs")
        self.neighbours = formation_neighbours(ref.offsets, uav, cfg.agent.max_neighbours)
        self.d_ref = ref.d_ref()
        nmpc_cfg = cfg.nmpc.model_copy(update={"max_neighbours": len(self.neighbours)})
        self.ctrl = NmpcController(nmpc_cfg)
        self.inbox = PlanInbox(uav, self.neighbours, links or LinkTable(cfg.links, cfg.seed), cfg.nmpc.dt)
        pred_ckpt = cfg.agent.predictor_ckpt
        if cfg.agent.predictor == "learned" and pred_ckpt is None:
            pred_ckpt = str(CKPT_DIR / "ours.pt")  # the shipped one
        self.predictor = make_predictor(cfg.agent.predictor, pred_ckpt)
        self.residual = self._load_residual(cfg)
        params = PointMassParams(mass=cfg.nmpc.mass, g0=cfg.nmpc.g0)
        self.feed = ResidualFeed(
            self.residual,
            cfg.nmpc.dt,
            params.mass,
            params.gravity,
            cfg.nmpc.horizon,
            cfg.agent.residual_max_n,
        )
        self.deadline_ms = cfg.agent.deadline_ms or 1e3 * cfg.nmpc.dt
        self.src = f"uav{uav}"
        self.epoch = new_epoch()  # this agent's session id in its plans' headers: a restart is a new sender
        self.mode = "fly"
        self._hold: tuple[float, np.ndarray] | None = None
        self.tick_ms: list[float] = []  # wall time of each tick [ms]
        self.tick_cpu_ms: list[float] = []  # CPU time of this thread in each tick [ms]: immune to contention
        self.step_cpu_ms: list[float] = []  # CPU time of the bare NmpcController.step in each tick [ms]
        self.last: TickOutput | None = None
        self.last_delta: np.ndarray | None = None  # (T, 3) residual forecast of the last tick, None = zero
        self.deadline_misses = 0
        self._status, self._stale = "ok", []  # last logged controller status and stale neighbours
        self._t_first = 0.0  # time of the first tick [s]
        self._held_unheard = False  # holding because a neighbour was never heard from
        self.follow = None  # LeaderReference when this UAV follows the leader's predicted track
        self._own: np.ndarray | None = None  # (6,) own state at the current tick
        if cfg.agent.reference == "predicted":
            self._init_follow(cfg.agent.leader, cfg.agent.reference_predictor)

    def _init_follow(self, lead: int, method: str) -> None:
        """``agent.reference: predicted``: a follower builds its reference from the leader's predicted track
        (``method``; ``oracle``: the leader's true path, from the scenario) offset by its formation slot; the
        leader flies its own path with separation only (no formation terms: it does not wait for anyone)."""
        ref = self.scenario.reference
        if not 0 <= lead < ref.n_uav:
            raise ValueError(f"agent.leader: uav {lead} is not in the scenario's {ref.n_uav} UAVs")
        if self.uav == lead:
            return
        if lead not in self.neighbours:
            raise ValueError(f"agent.leader: uav {lead} is not among uav{self.uav}'s neighbours "
                             "(raise agent.max_neighbours)")  # fmt: skip
        from swarmrt.predictor.neighbour import LeaderReference

        self.follow = LeaderReference(
            method, (lambda times: ref.ref(lead, times)) if method == "oracle" else None
        )
        self._lead, self._slot_offset = lead, ref.offsets[self.uav] - ref.offsets[lead]
        log.info("uav%d: following uav%d's track predicted by %s", self.uav, lead, method)

    def _load_residual(self, cfg: RunConfig):
        """This UAV's residual model; with ``agent.residual_fallback`` a missing torch/checkpoint flies nominal."""
        choice = cfg.residual_for(self.uav)
        try:
            model = make_residual(choice.model, choice.ckpt, horizon=cfg.nmpc.horizon)
        except (ImportError, OSError, ValueError) as exc:
            if not cfg.agent.residual_fallback:
                raise
            log.warning(
                "uav%d: residual model %r unavailable (%s); flying nominal DNMPC (zero)",
                self.uav,
                choice.model,
                exc,
            )
            return ZeroResidual()
        if model.horizon > cfg.nmpc.horizon:
            log.warning("uav%d: residual horizon T=%d > N=%d; using the first N", self.uav, model.horizon,
                        cfg.nmpc.horizon)  # fmt: skip
        if "torch" in sys.modules:  # a learned model: one intra-op thread per agent process, warmed up now
            sys.modules["torch"].set_num_threads(cfg.agent.torch_threads)
            try:  # numpy's BLAS too: idle BLAS workers spinning beside torch doubled the diffusion call
                from threadpoolctl import threadpool_limits

                threadpool_limits(cfg.agent.torch_threads)
            except ImportError:
                pass
            warm_up(model, cfg.nmpc.mass * cfg.nmpc.g0)
        return model

    # ------------------------------------------------------------------ modes
    def set_mode(self, mode: str, t: float, pos: np.ndarray, why: str = "request") -> None:
        if self.mode == "estop" or mode == self.mode:
            return  # estop is latched
        level = logging.WARNING if mode == "estop" else logging.INFO
        log.log(
            level, "uav%d: mode %s -> %s (%s) at (%.2f, %.2f, %.2f)", self.uav, self.mode, mode, why, *pos
        )
        self.mode = mode
        self._hold = None if mode == "fly" else (t, np.asarray(pos, dtype=float).copy())

    def reference(self, t: float) -> np.ndarray:
        """x_ref (N+1, 6) on ``t + k dt`` for the current mode."""
        times = t + self.ctrl.grid
        if self._hold is None:
            if self.follow is not None:
                return self._follow_reference(times)
            return self.scenario.reference.ref(self.uav, times)
        t0, p0 = self._hold
        ref = np.zeros((times.size, 6))
        ref[:, :3] = p0
        if self.mode == "land":
            ref[:, 2] = np.maximum(p0[2] - LAND_SPEED * (times - t0), 0.0)
            ref[:, 5] = np.where(ref[:, 2] > 0.0, -LAND_SPEED, 0.0)
        return ref

    def _follow_reference(self, times: np.ndarray) -> np.ndarray:
        """x_ref (K, 6) on ``times`` (K,): the leader's predicted (pos, vel) + this UAV's slot offset from it;
        before the leader was heard from, this UAV's own state extrapolated at constant velocity."""
        if not self.inbox.history[self._lead]:
            x = self.scenario.reference.ref(self.uav, times[:1])[0] if self._own is None else self._own
            ref = np.tile(x, (times.size, 1))
            ref[:, :3] += np.outer(times - times[0], x[3:6])
            return ref
        x = self.follow.state(*self._lead_track(), times)
        x[:, :3] += self._slot_offset
        return x

    def _lead_track(self) -> tuple[np.ndarray, np.ndarray]:
        """The leader's track as received: times (H,) [s], positions (H, 3) [m] (its plans' first samples)."""
        hist = self.inbox.history[self._lead]
        return np.array([h[0] for h in hist]), np.array([h[1] for h in hist], dtype=float)

    def _follow_inputs(self, t: float, nbrs: list[NeighbourInput]) -> None:
        """With ``agent.reference: predicted``: a follower replaces the leader's fresh or late plan by the
        leader's predicted track (followers do not know the leader's plan, only where it was); the leader
        keeps separation only."""
        for nb in nbrs:
            if self.follow is None:
                nb.d_ref = None
            elif (
                nb.uav == self._lead and nb.plan is not None and covers(nb.plan, t, self.cfg.nmpc.stale_after)
            ):
                nb.plan = self.follow.trajectory(*self._lead_track())

    # ------------------------------------------------------------------ tick
    def tick(self, state: VehicleState, gone: Collection[int] = ()) -> TickOutput:
        """One control period from ``state``: the setpoint to send and the plan to broadcast (None when the
        controller has no finite plan). ``gone``: neighbours whose agent is known dead (liveliness lost): their
        vehicles hold position, so they are avoided where they stopped (see :meth:`PlanInbox.neighbour_inputs`)."""
        tic, cpu0 = time.perf_counter(), time.thread_time()
        t = state.t
        x0 = state.x
        if not self.tick_ms:
            self._t_first = t
        self._own = np.asarray(x0[:6], dtype=float)
        self.inbox.release(t)
        self._hold_until_heard(t, state.pos)
        nbrs = self.inbox.neighbour_inputs(
            t, self.d_ref, self.predictor, self.cfg.nmpc.stale_after, self._slot, t + self.ctrl.grid, gone
        )
        if self.cfg.agent.reference == "predicted":
            self._follow_inputs(t, nbrs)
        delta, spread = self.feed.forecast(state.k, t, state.pos, state.vel, self.ctrl.previous)
        x_ref = self.reference(t)
        cpu1 = time.thread_time()
        res = self.ctrl.step(t, x0, x_ref, nbrs, delta, spread)
        self.step_cpu_ms.append(1e3 * (time.thread_time() - cpu1))
        self.feed.applied(state.k, res.u0)
        self.last_delta = delta
        u0 = res.u0
        if not np.all(np.isfinite(u0)):  # never happens with the shipped solvers; never send it if it does
            u0, res.status = self.ctrl.params.hover_force(), "bad_output"
        plan, finite = None, bool(np.all(np.isfinite(res.x_plan)))
        if finite:
            # built without validation: the content is ours and finite (checked here), and every receiver
            # validates at decode; validating here cost ~0.1 ms a tick (17 x 2 Vec3s)
            plan = PlanBroadcast.model_construct(
                header=Header.model_construct(src=self.src, seq=state.k, stamp=t, epoch=self.epoch),
                uav=self.uav,
                t0=t,
                dt=self.cfg.nmpc.dt,
                pos=res.x_plan[:, :3].tolist(),
                vel=res.x_plan[:, 3:6].tolist(),
            )
        p = self.ctrl.params
        d0 = np.zeros(3) if delta is None else np.asarray(delta[0], dtype=float)
        nxt = res.x_plan[1] if finite else np.concatenate([state.pos, np.zeros(3)])  # no plan: hold here
        sp = Setpoint(
            k=state.k,
            t=t,
            force=u0,
            acc=(u0 - d0) / p.mass + p.gravity,
            pos=nxt[:3],
            vel=nxt[3:6],
            plan=res.x_plan,
            status=res.status,
            solve_ms=float(res.solve_ms),
        )
        ms = 1e3 * (time.perf_counter() - tic)
        self.tick_ms.append(ms)
        self.tick_cpu_ms.append(1e3 * (time.thread_time() - cpu0))
        self.deadline_misses += int(ms > self.deadline_ms)
        self.last = TickOutput(sp, plan, res, ms)
        self._log_changes(res)
        return self.last

    def held_plan(self, state: VehicleState) -> PlanBroadcast:
        """The plan to broadcast while this UAV's own failsafe holds it (its agent does not command: see
        ``agents.process``): ``state``'s position over the horizon, at rest. Neighbours then avoid it where it
        is, and its sequence numbers do not stop (a gap there counts as lost plans at the receivers)."""
        pos = np.tile(np.asarray(state.pos, dtype=float), (self.cfg.nmpc.horizon + 1, 1))
        return PlanBroadcast.model_construct(
            header=Header.model_construct(src=self.src, seq=state.k, stamp=state.t, epoch=self.epoch),
            uav=self.uav,
            t0=state.t,
            dt=self.cfg.nmpc.dt,
            pos=pos.tolist(),
            vel=np.zeros_like(pos).tolist(),
        )

    def _hold_until_heard(self, t: float, pos: np.ndarray) -> None:
        """A flying agent that has not heard from every neighbour ``HEAR_WITHIN_S`` after its first tick holds
        where it is until it has, then flies on (docs/BENCHMARKS.md, "Neighbours never heard from": under 100 %
        plan loss, avoiding their slots alone let two UAVs pass 0.07 m apart, holding kept 1.19 m; holding from
        the first tick turned every link delay into a hold at the start, and after 1 s rather than 2 s it held
        more agents at 95 % loss, whose catch-up later cost separation)."""
        if self.mode == "fly" and self.inbox.never_heard and t - self._t_first >= HEAR_WITHIN_S - 1e-9:
            log.warning("uav%d: neighbour(s) %s not heard from within %.1f s: holding until they are", self.uav,
                        self.inbox.never_heard, HEAR_WITHIN_S)  # fmt: skip
            self.set_mode("hold", t, pos, why=f"neighbour(s) {self.inbox.never_heard} never heard from")
            self._held_unheard = True
        elif self._held_unheard and not self.inbox.never_heard:
            self._held_unheard = False
            if self.mode == "hold":  # an operator's land or e-stop meanwhile stays
                self.set_mode("fly", t, pos, why="every neighbour heard from")

    def _slot(self, j: int, times: np.ndarray) -> np.ndarray:
        """(K, 6) where neighbour j is assumed to be at ``times`` (K,) while never heard from, flown with the
        stale margin and no formation term: its formation slot while this agent flies (j flies the mission
        too), its slot when this agent stopped flying, held still, while it holds or lands (j, not hearing
        us either, holds too; hearing us, it avoids us itself)."""
        if self._hold is None:
            return self.scenario.reference.ref(j, times)
        x = np.zeros((times.size, 6))
        x[:, :3] = self.scenario.reference.ref(j, np.array([self._hold[0]]))[0, :3]
        return x

    def _log_changes(self, res: NmpcResult) -> None:
        """Log when the controller falls back or recovers, and when neighbours go stale or fresh: on changes
        only, never per tick (a field team reads these in the journal)."""
        if res.status != self._status:
            if res.status == "ok":
                log.info("uav%d: controller ok again (was %s)", self.uav, self._status)
            else:
                log.warning("uav%d: controller %s: %s", self.uav, res.status, res.detail or "no detail")
            self._status = res.status
        # never-heard neighbours are logged when they hold the agent (_hold_until_heard)
        stale = sorted(n.uav for n in res.neighbours if n.stale and n.source != "assumed")
        if stale != self._stale:
            if stale:
                log.warning(
                    "uav%d: no fresh plan from neighbour(s) %s: avoiding them on %s with the stale margin, "
                    "formation terms off",
                    self.uav,
                    stale,
                    ", ".join(sorted({_SOURCES.get(n.source, n.source) for n in res.neighbours if n.stale})),
                )
            else:
                log.info("uav%d: every neighbour's plan fresh again", self.uav)
            self._stale = stale

    @property
    def stale_now(self) -> int:
        """Neighbours handled with the stale fallback in the last tick."""
        return 0 if self.last is None else sum(1 for n in self.last.result.neighbours if n.stale)
