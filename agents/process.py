"""The per-UAV process: ``DroneAgent`` on the bus, flying a :class:`~agents.vehicle.Vehicle`.

Reads its vehicle's newest state (:class:`~agents.sim_vehicle.SimBusVehicle`: the simulator's ``DroneState``)
and subscribes to its neighbours' plans, run control, mode requests and e-stop; publishes its plan, then sends
the setpoint to the vehicle (so a neighbour's plan for tick k is always on the wire before the sim can start
tick k+1), a status heartbeat every ``agent.status_every`` ticks and a final report. Callbacks never run
Python code: every subscription is a ring channel drained in this loop.

Lockstep: before tick k the agent waits (``agent.plan_wait_s`` wall time at most) until every *live*
neighbour's plan of tick k-1 has physically arrived, so the same plans are used whatever the scheduling;
a silent or dead neighbour is not waited for (the controller's stale fallback takes over).

Loss of the vehicle: when the vehicle's link signal goes (:meth:`Vehicle.link_up` False: the sim's liveliness
token vanished) or no state came for ``agent.vehicle_lost_after_s`` of wall time (plus
``sim.lockstep_timeout_s`` in lockstep, where the sim may be waiting for a slow agent), the agent logs it,
publishes an ``AgentStatus`` with ``vehicle_lost`` at once and sends no setpoint until states flow again (a
state that arrives while the link signal says "gone" is not answered). The vehicle's own failsafe holds it.

Publications: plans drop under congestion (zenoh ``DROP``) at ``interactive_high`` priority and never block
the tick; the status heartbeat drops too; only the final report blocks.

Real link latency: every plan carries its sender's host wall clock at the put (``header.wall``); the receiver
takes the wall clock when zenoh hands the sample over, and reports the difference per link
(``LinkReport.real_latency_ms_*``, on the two hosts' clocks; the supervisor corrects it by their measured
offsets). It is what the network and zenoh took, the emulated delay and loss not included.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from collections import deque

import numpy as np

from agents.drone import DroneAgent
from agents.sim_vehicle import HoldSafe, SimBusVehicle
from agents.vehicle import Vehicle, VehicleState
from bus_schemas import (
    AgentReport,
    AgentStatus,
    EStop,
    Header,
    LinkReport,
    ModeRequest,
    PlanBroadcast,
    RunControl,
    keys,
)
from swarmrt import logs
from swarmrt.bus import Bus
from swarmrt.config import RunConfig
from swarmrt.configgate import Announcement, check_against_reference
from swarmrt.runcontrol import ControlSource, trusted_control
from swarmrt.security.src import src_matches
from swarmrt.timesync import TimeProbe

log = logging.getLogger(__name__)
LIVELINESS_EVERY_S = 0.01  # a lockstep wait re-reads the neighbours' liveliness this often
REAL_LATENCY_SAMPLES = 20_000  # per link: a 16-minute run at 20 Hz, ~0.5 MB for six links


def _q(x: list[float], q: float) -> float | None:
    return float(np.percentile(x, q)) if len(x) else None


def _clock_fields(probe: TimeProbe | None) -> dict:
    est = probe.estimate() if probe is not None else None
    return {} if est is None else {"clock_offset_ms": est[0], "clock_rtt_ms": max(est[1], 0.0)}


class AgentProcess:
    def __init__(
        self,
        uav: int,
        cfg: RunConfig,
        bus: Bus,
        vehicle: Vehicle | None = None,
        conf: Announcement | None = None,
    ) -> None:
        self.uav, self.cfg, self.bus = uav, cfg, bus
        self.conf = conf  # its config token, declared (and checked) before a MAVLink vehicle takes off
        self.agent = DroneAgent(uav, cfg)
        self.swarm = cfg.swarm
        if vehicle is None and cfg.vehicle.backend == "mavlink":  # PX4 offboard / ArduPilot GUIDED
            from agents.mavlink_run import for_run  # pymavlink only where it is used

            vehicle = for_run(bus, cfg, uav)  # flies to its start position first
        self.vehicle = (
            vehicle if vehicle is not None else SimBusVehicle(bus, cfg.swarm, uav, HoldSafe.of(cfg))
        )
        self._holds_force = bool(getattr(self.vehicle, "holds_force", False))  # Vehicle.holds_force
        self._tokens = {j: keys.alive(cfg.swarm, "agent", f"uav{j}") for j in self.agent.neighbours}
        self._seen_up: set[int] = set()  # neighbours whose liveliness token was seen
        self._cmd_keys = {j: keys.alive(cfg.swarm, "commanding", f"uav{j}") for j in self.agent.neighbours}
        self._seen_cmd: set[int] = set()  # neighbours whose "commanding" token was seen
        self._cmd_token = None  # our "commanding" token, declared while we command the vehicle
        self._gone_logged: frozenset[int] = frozenset()
        self._real_latency: dict[int, deque[float]] = {
            j: deque(maxlen=REAL_LATENCY_SAMPLES) for j in self.agent.neighbours
        }  # [s] per neighbour: arrival wall clock here - header.wall there
        a = self.agent
        log.info(
            "start-up: neighbours %s, N=%d, solver %s, predictor %s, residual %s, vehicle %s",
            a.neighbours, cfg.nmpc.horizon, cfg.nmpc.solver, a.predictor.name, a.residual.name,
            type(self.vehicle).__name__,
        )  # fmt: skip

    def run(self, stop=None) -> int:
        a, bus, sw, me, veh = self.agent, self.bus, self.swarm, self.uav, self.vehicle
        self._plan_arrived = threading.Event()  # set by any neighbour's plan: _wait_plans blocks on it
        plan_subs = [
            bus.subscribe(
                keys.plan(sw, j), PlanBroadcast, capacity=256, wake=self._plan_arrived, check=src_matches
            )
            for j in a.neighbours
        ]
        ctrl_sub = bus.subscribe(keys.control(sw), RunControl, capacity=8, check=src_matches)
        self.ctrl = ControlSource.from_env()  # whose RunControl is obeyed (the sim's)
        mode_sub = bus.subscribe(keys.mode(sw), ModeRequest, capacity=16)
        estop_sub = bus.subscribe(keys.estop(sw), EStop, capacity=4)
        plan_pub = bus.publisher(keys.plan(sw, me), priority="interactive_high")
        status_pub = bus.publisher(keys.status(sw, me))
        report_pub = bus.publisher(keys.report(sw, me), block=True)
        token = bus.declare_token(keys.alive(sw, "agent", f"uav{me}"))
        conf = self.conf or Announcement(bus, self.cfg, f"uav{me}")  # its fingerprint, checked before ready
        self._clock = TimeProbe(bus, sw, f"uav{me}")  # its host clock's offset to the supervisor's
        live = bus.liveliness(keys.all_alive(sw, "agent"))
        self._cmd_live = bus.liveliness(keys.all_alive(sw, "commanding"))
        want = set(self._tokens.values())
        # half the sim's start-up wait: a neighbour whose token does not get through (seen once over real 40 %
        # drop: 60 s) must not make this agent ready just as the sim gives up on it
        wait_s = 0.5 * self.cfg.sim.startup_timeout_s
        deadline = time.monotonic() + wait_s
        while not want <= live.alive() and time.monotonic() < deadline:
            time.sleep(0.005)  # neighbours' subscriptions are declared before their tokens
        missing = sorted(int(k.rsplit("uav", 1)[-1]) for k in want - live.alive())
        if missing:
            log.warning("neighbour(s) %s not up after %.0f s; starting without them", missing, wait_s)
        if not conf.checked:
            check_against_reference(bus, conf, sw, self.cfg.sim.startup_timeout_s, stop)  # ConfigRefused
        ready = bus.declare_token(keys.alive(sw, "ready", f"uav{me}"))
        log.info("ready (%s clock); waiting for the first state", self.cfg.clock)
        lockstep = self.cfg.clock == "lockstep"
        subs = [ctrl_sub, mode_sub, estop_sub, *plan_subs]
        done, last = False, None
        self._lost_since: float | None = None  # wall time the vehicle was declared lost
        self._lost_events, self._lost_s, self._sent_lost = 0, 0.0, 0
        self._steady_at: float | None = None  # wall time its link has been steady long enough to fly again
        self._link_holds = 0
        lost_after = self.cfg.agent.vehicle_lost_after_s + (
            self.cfg.sim.lockstep_timeout_s if lockstep else 0.0
        )
        self._last_state_wall = time.monotonic()
        while not done and not (stop is not None and stop.requested):
            for _, c, _ in ctrl_sub.drain():
                done |= trusted_control(c, self.ctrl) and c.event == "done"
            for _ in estop_sub.drain():
                a.set_mode("estop", *self._where(last), why="EStop")
                self._steady_at = None  # an operator's mode is never undone by the link's rejoin
            for _, m, _ in mode_sub.drain():
                if m.target is None or m.target == me:
                    a.set_mode(m.mode, *self._where(last), why="ModeRequest")
                    self._steady_at = None
            state = veh.state(timeout_s=0.05)
            if self._vehicle_lost(state, last, lost_after, status_pub, subs):
                continue
            logs.set_sim_time(state.t)
            if self._waiting_for_steady(state):
                self._publish(plan_pub, a.held_plan(state))
                continue
            self._drain_plans(plan_subs)
            if lockstep and state.k > 0:
                self._wait_plans(plan_subs, state.k - 1, live)
            out = a.tick(state, self._gone(live))
            if out.plan is not None:
                self._publish(plan_pub, out.plan)
            veh.send(out.setpoint)
            self._commanding(True)
            self._sent_lost += self._lost_since is not None  # 0 by design: counted to show it
            last = state
            if state.k % self.cfg.agent.status_every == 0:
                status_pub.put(self._status(state, subs))
        why = "run done" if done else "stop requested"
        veh.finish()  # MAVLink (agents.mavlink_run): no stall hold after the run
        log.info("%s after %d ticks; %d skipped states, %d solver fallbacks, %d stale-neighbour ticks",
                 why, len(a.tick_ms), veh.stats.skipped, a.ctrl.stats.failures,
                 a.ctrl.stats.stale_neighbours)  # fmt: skip
        report_pub.wait_matching(1.0)
        report_pub.put(self._report(subs))
        time.sleep(0.1)
        self._commanding(False)
        if self._cmd_token is not None:
            self._cmd_token.close()
        ready.undeclare()
        conf.close()
        self._clock.close()
        token.undeclare()
        veh.close()
        log.info("shut down")
        return 0

    def _vehicle_lost(self, state, last, lost_after: float, status_pub, subs) -> bool:
        """Tracks loss of the vehicle; True when this loop pass must not command (no state, or lost)."""
        now = time.monotonic()
        link = self.vehicle.link_up()
        if state is not None and link is not False:
            self._last_state_wall = now
            if self._lost_since is not None:
                gap = now - self._lost_since
                self._lost_s += gap
                self._lost_since = None
                # lost in flight, or the run started without it
                held = (last is not None or state.k > 0) and self._hold_until_steady(state, now)
                if not held:
                    log.warning("vehicle back after %.2f s without it: commanding again", gap)
            return False
        silent = now - self._last_state_wall
        if self._lost_since is None and (link is False or silent > lost_after):
            self._lost_since, self._lost_events = now, self._lost_events + 1
            why = (
                "its link signal is gone (sim liveliness)"
                if link is False
                else f"no state for {silent:.2f} s"
            )
            log.error("vehicle lost: %s; not commanding it (its failsafe holds it)", why)
            self._commanding(False)
            if last is not None:
                status_pub.put(self._status(last, subs))
        return True

    @staticmethod
    def _publish(plan_pub, plan) -> None:
        """``plan`` on the bus, stamped with the wall time (the receivers' real-latency measure)."""
        h = plan.header
        plan_pub.put(plan.model_copy(update={"header": h.model_copy(update={"wall": time.time()})}))

    def _waiting_for_steady(self, state: VehicleState) -> bool:
        """After :meth:`_hold_until_steady`: True while a force-holding vehicle waits for its link to be steady
        (the agent sends nothing, its ``commanding`` token stays down and the vehicle's failsafe holds it). When
        the wait is over, the agent commands again, or a setpoint vehicle held in mode hold flies on (an
        operator's land or e-stop meanwhile stays)."""
        if self._steady_at is None:
            return False
        if time.monotonic() < self._steady_at:
            return self._holds_force
        self._steady_at = None
        if self._holds_force:
            log.warning("vehicle link steady for %g s: commanding again", self.cfg.agent.rejoin_steady_s)
        elif self.agent.mode == "hold":
            self.agent.set_mode("fly", state.t, state.pos, why="vehicle link steady again")
        return False

    def _hold_until_steady(self, state: VehicleState, now: float) -> bool:
        """The vehicle is back after a loss in flight: it is held until it has answered
        ``agent.rejoin_steady_s`` without another loss (each loss starts the wait again), then it flies on. A
        vehicle that holds the last force (the simulator) is left to its failsafe meanwhile
        (:meth:`_waiting_for_steady`): a command the agent sent now, from a late state, may be the one flown
        through the next loss. One that flies setpoints (MAVLink) is held by the agent where it is (mode hold).

        Measured without it (``swarmrt eval faults --only netdrop-40``, the lossy UAV's link flapping every
        1-2 s): between losses its agent chased its slot, 2-3 m ahead, at full tilt; the commands held by the sim
        over the next loss took it to 7-11 m/s, and it passed a neighbour 0.07-0.42 m apart in 4 runs of 9. The
        same from its first state when the run started without it (its first state at 1.5 s, the slot 2.2 m
        ahead: 8 m/s and 0.32 m).

        Realtime only: a lockstep sim waits for every command, so no state is late and nothing is flown
        through a loss (and a lockstep agent that sent nothing would stall the sim). True when it holds."""
        steady = self.cfg.agent.rejoin_steady_s
        if steady <= 0 or self.cfg.clock != "realtime":
            return False
        a = self.agent
        if self._steady_at is not None:  # lost again while it waited: the wait starts again
            self._steady_at = now + steady
            log.warning("vehicle back, lost again while it waited: waiting %g s more", steady)
        elif self._holds_force:
            self._link_holds += 1
            self._steady_at = now + steady
            log.warning("vehicle back after a loss in flight: leaving it to its failsafe until its link has "
                        "been steady for %g s", steady)  # fmt: skip
        elif a.mode == "fly":
            self._link_holds += 1
            a.set_mode(
                "hold",
                state.t,
                state.pos,
                why=f"vehicle back after a loss; flying on after {steady:g} s steady",
            )
            self._steady_at = now + steady
        else:
            return False
        return True

    def _commanding(self, on: bool) -> None:
        """Declare (on) or undeclare our ``alive/commanding/uav<i>`` token: neighbours avoid a UAV whose
        token went as held where it stopped (:meth:`_gone`), as for a dead agent."""
        if self._cmd_token is None:
            self._cmd_token = self.bus.token_switch(keys.alive(self.swarm, "commanding", f"uav{self.uav}"))
        self._cmd_token.set(on)  # never waits on the network (TokenSwitch: a congested peer held it 22 s)

    @staticmethod
    def _where(state: VehicleState | None) -> tuple[float, np.ndarray]:
        if state is None:
            return 0.0, np.zeros(3)
        return state.t, np.asarray(state.pos)

    def _drain_plans(self, plan_subs) -> None:
        real = self._real_latency
        for sub in plan_subs:
            for _, p, wall in sub.drain(wall=True):
                self.agent.inbox.put(p)
                if p.header.wall > 0.0 and p.uav in real:
                    real[p.uav].append(wall - p.header.wall)

    def _up(self, live) -> set[int]:
        """Neighbours whose agent's liveliness token is declared now."""
        alive = live.alive()
        return {j for j, key in self._tokens.items() if key in alive}

    def _gone(self, live) -> frozenset[int]:
        """Neighbours whose agent was alive and whose liveliness token has vanished, or that commanded their
        vehicle and no longer do (their ``commanding`` token went: vehicle lost): their vehicles hold.

        Silence alone does not make a neighbour gone: a silent neighbour flies its slot
        (:mod:`agents.inbox`), so only these tokens tell the others that it stopped."""
        up = self._up(live)
        self._seen_up |= up
        alive = self._cmd_live.alive()
        cmd_up = {j for j, key in self._cmd_keys.items() if key in alive}
        self._seen_cmd |= cmd_up
        gone = frozenset((self._seen_up - up) | (self._seen_cmd - cmd_up))
        if gone != self._gone_logged:
            if gone - self._gone_logged:
                log.warning(
                    "neighbour(s) %s gone (liveliness) or not commanding: avoided where their vehicles hold",
                    sorted(gone - self._gone_logged),
                )
            if self._gone_logged - gone:
                log.info("neighbour(s) %s back", sorted(self._gone_logged - gone))
            self._gone_logged = gone
        return gone

    def _wait_plans(self, plan_subs, seq: int, live) -> None:
        deadline = time.monotonic() + self.cfg.agent.plan_wait_s
        inbox = self.agent.inbox
        arrived, next_live = self._plan_arrived, 0.0
        while True:
            now = time.monotonic()
            if now >= next_live:  # liveliness changes rarely: look every ~10 ms
                among = self._up(live)
                next_live = now + LIVELINESS_EVERY_S
            if inbox.has_plans_upto(seq, among) or now > deadline:
                return
            arrived.clear()
            self._drain_plans(plan_subs)  # drained after the clear: a plan arriving now sets it again
            if inbox.has_plans_upto(seq, among):
                return
            arrived.wait(min(LIVELINESS_EVERY_S, max(deadline - now, 0.0)))

    def _decode_errors(self, subs) -> int:
        return sum(s.decode_errors for s in subs) + self.vehicle.stats.decode_errors

    def _status(self, state: VehicleState, subs) -> AgentStatus:
        a = self.agent
        return AgentStatus(
            header=Header(src=a.src, seq=state.k, stamp=state.t, epoch=a.epoch),
            uav=self.uav,
            k=state.k,
            t=state.t,
            mode=a.mode,
            tick_ms=float(a.tick_ms[-1]),
            deadline_misses=a.deadline_misses,
            solver_failures=a.ctrl.stats.failures,
            decode_errors=self._decode_errors(subs),
            neighbours_stale=a.stale_now,
            plans_received=sum(a.inbox.received.values()),
            plans_dropped_injected=a.inbox.dropped_injected,
            vehicle_lost=self._lost_since is not None,
            **_clock_fields(getattr(self, "_clock", None)),
        )

    def _report(self, subs) -> AgentReport:
        a = self.agent
        links = []
        for name, s in a.inbox.link_stats().items():
            src, dst = name.split("->")
            lat = [1e3 * v for v in s["latency_s"]]
            real = [1e3 * v for v in self._real_latency.get(int(src), ())]
            links.append(
                LinkReport(
                    src=int(src),
                    dst=int(dst),
                    sent=s["sent"],
                    received=s["received"],
                    delivered=s["delivered"],
                    dropped_injected=s["dropped_injected"],
                    lost_real=max(s["lost_real"], 0),
                    latency_ms_median=_q(lat, 50),
                    latency_ms_p99=_q(lat, 99),
                    real_latency_ms_median=_q(real, 50),
                    real_latency_ms_p99=_q(real, 99),
                )
            )
        st = a.ctrl.stats
        return AgentReport(
            header=Header(src=a.src, seq=0, stamp=0.0, epoch=a.epoch),
            uav=self.uav,
            pid=os.getpid(),
            ticks=len(a.tick_ms),
            tick_ms_median=_q(a.tick_ms, 50),
            tick_ms_p99=_q(a.tick_ms, 99),
            tick_ms_max=float(max(a.tick_ms)) if a.tick_ms else None,
            tick_cpu_ms_median=_q(a.tick_cpu_ms, 50),
            tick_cpu_ms_p99=_q(a.tick_cpu_ms, 99),
            step_cpu_ms_median=_q(a.step_cpu_ms, 50),
            step_cpu_ms_p99=_q(a.step_cpu_ms, 99),
            solve_ms_median=_q(st.solve_ms, 50),
            solve_ms_p99=_q(st.solve_ms, 99),
            deadline_misses=a.deadline_misses,
            solver_failures=st.failures,
            bad_inputs=st.bad_inputs,
            rejected_plans=st.rejected_plans,
            stale_neighbour_ticks=st.stale_neighbours,
            decode_errors=self._decode_errors(subs),
            torch_loaded="torch" in sys.modules,
            peak_rss_mb=_peak_rss_mb(),
            links=links,
            residual_model=a.residual.name,
            residual_ms_median=_q(a.feed.ms, 50),
            residual_ms_p99=_q(a.feed.ms, 99),
            residual_failures=a.feed.failures,
            residual_rejected=a.feed.rejected,
            never_heard=a.inbox.never_heard,
            unheard_neighbour_ticks=a.inbox.unheard_ticks,
            plans_other_epoch=a.inbox.epoch_ignored,
            plans_implausible=a.inbox.implausible,
            neighbour_restarts=sum(a.inbox.restarts.values()),
            states_skipped=self.vehicle.stats.skipped,
            bus_overwritten=sum(sb.overwritten for sb in subs)
            + self.vehicle.stats.extra.get("overwritten", 0),
            vehicle_lost_events=self._lost_events,
            rejoin_holds=self._link_holds,
            vehicle_lost_s=self._lost_s + (time.monotonic() - self._lost_since if self._lost_since else 0.0),
            setpoints_while_lost=self._sent_lost,
            src_mismatch_dropped=sum(sb.src_mismatch for sb in subs),
            vehicle_counts=self.vehicle.report() if hasattr(self.vehicle, "report") else {},
        )


def _peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
