"""The simulator process: owns time and the true dynamics of all M UAVs; publishes states, takes commands.

Start-up: declares its liveliness token, then waits (``sim.startup_timeout_s``) until the supervisor and
every agent have declared their *ready* tokens, so no tick-0 message is lost.

Lockstep: tick k+1 starts once a command for tick k has arrived from every live agent, or after
``sim.lockstep_timeout_s`` of wall time, in which case the missing UAVs keep their last command (counted).
With ``launch.restart: on-failure``, a lockstep sim whose agent has gone waits for it to come back (up to
``launch.restart_delay_s + sim.startup_timeout_s`` of wall time): sim time stands still while the launcher
restarts it, and the tick's state is published again for the restarted agent, which rejoins at that tick.
(Without the pause the others flew on at 4-5x real time while it booted: 6 s of sim time passed before its
first command.)
Realtime: ticks follow the wall clock (``Rate``); each tick hands the newest command of each UAV (the one
made for the latest tick, never one for a tick ahead of the sim: rejected) to :meth:`Simulator.step`, which
ages it by its tick exactly as in lockstep, so a UAV whose agent stopped commanding enters the failsafe after
``sim.failsafe_after_s`` in both modes. In both, a UAV whose agent's liveliness token has gone (it was seen
before) is passed as ``lost``: the failsafe engages at once (``sim.failsafe_on_agent_loss``).
At the end it publishes its :class:`SimReport` (in parts of 256 UAVs), then ``RunControl(done)``, and exits.

Publications: states at ``real_time`` priority and the clock at ``data_high``, both dropped under congestion
(zenoh ``DROP``) so one congested link can never stall the tick for everyone (with ``BLOCK``, 40 % packet drop
on one drone's link stalled every process for 3.9 s); run control and the report block (rare, must arrive).
Realtime reads keep the newest command per UAV and count the superseded ones (``commands_skipped``).
"""

from __future__ import annotations

import logging
import os
import time

from bus_schemas import Command, Header, RunControl, SimClock, SimReport, keys
from bus_schemas.messages import SIM_REPORT_PART_UAVS
from sim.core import Simulator
from swarmrt import logs
from swarmrt.bus import Bus
from swarmrt.clock import Rate
from swarmrt.config import RunConfig
from swarmrt.configgate import Announcement, SimGate
from swarmrt.security.src import src_matches

log = logging.getLogger(__name__)


def wait_ready(
    bus: Bus, swarm: str, n_uav: int, timeout: float, stop=None, gate: SimGate | None = None
) -> None:
    """Blocks until the supervisor and all agents are ready (and, with ``gate``, have announced the
    supervisor's config fingerprint); raises TimeoutError naming who is missing, ConfigRefused naming the
    differing keys of a drifted process (:mod:`swarmrt.configgate`)."""
    live = bus.liveliness(keys.all_alive(swarm))
    want = {keys.alive(swarm, "ready", f"uav{i}") for i in range(n_uav)} | {
        keys.alive(swarm, "ready", "supervisor")
    }
    deadline = time.monotonic() + timeout
    log.info("waiting up to %.0f s for the supervisor and %d agents to be ready", timeout, n_uav)
    while True:
        have = live.alive()
        if gate is not None:
            gate.check(have)  # ConfigRefused: the run does not start
        unconfigured = gate.missing(have) if gate is not None else []
        if want <= have and not unconfigured:
            break
        if time.monotonic() > deadline or (stop is not None and stop.requested):
            missing = sorted(k.rsplit("/", 1)[-1] for k in want - have)
            missing += [f"{n} (config fingerprint)" for n in unconfigured]
            raise TimeoutError(f"not ready after {timeout:.0f} s: {', '.join(missing)}")
        time.sleep(0.005)
    live.close()
    log.info("the supervisor and all %d agents are ready", n_uav)


class SimServer:
    def __init__(self, cfg: RunConfig, bus: Bus) -> None:
        self.cfg, self.bus = cfg, bus
        self.sim = Simulator(cfg)
        self.swarm = cfg.swarm
        self.held = 0
        self.skipped = 0  # realtime commands superseded before a tick used them
        self._seen: set[int] = set()  # UAVs whose agent token was ever alive
        self._gone_at: dict[int, float] = {}  # lockstep with restarts: gone agents -> wall time they went
        self._rejoin_s = (
            cfg.launch.restart_delay_s + cfg.sim.startup_timeout_s
        )  # how long a gone agent is awaited

    def run(self, stop=None) -> int:
        cfg, bus, sim, M = self.cfg, self.bus, self.sim, self.sim.n_uav
        log.info(
            "start-up: swarm=%s n_uav=%d clock=%s dt=%g s duration=%g s (%d ticks) scenario=%s pid=%d",
            self.swarm,
            M,
            cfg.clock,
            cfg.nmpc.dt,
            cfg.duration_s,
            cfg.steps,
            cfg.scenario.name,
            os.getpid(),
        )
        token = bus.declare_token(keys.alive(self.swarm, "sim", "sim"))
        state_pubs = [bus.publisher(keys.state(self.swarm, i), priority="real_time") for i in range(M)]
        clock_pub = bus.publisher(keys.clock(self.swarm), priority="data_high")
        ctrl_pub = bus.publisher(keys.control(self.swarm), block=True)
        report_pub = bus.publisher(keys.sim_report(self.swarm), block=True)
        cmds = bus.subscribe(keys.all_cmds(self.swarm), Command, capacity=64 * M, check=src_matches)
        agents = bus.liveliness(keys.all_alive(self.swarm, "agent"))
        conf = Announcement(bus, cfg, "sim")
        gate = SimGate(bus, cfg, conf)
        wait_ready(bus, self.swarm, M, cfg.sim.startup_timeout_s, stop, gate)
        gate.close()
        ctrl_pub.put(
            RunControl(
                header=Header(src="sim", seq=0, stamp=sim.t), event="start", k=0, t=sim.t, pid=os.getpid()
            )
        )
        lockstep = cfg.clock == "lockstep"
        rate = None if lockstep else Rate(cfg.nmpc.dt)
        latest: dict[int, Command] = {}
        log.info("tick 0: run started")
        for k in range(cfg.steps):
            logs.set_sim_time(sim.t)
            if stop is not None and stop.requested:
                log.warning("stop requested (signal) at tick %d: ending the run early", k)
                break
            for i, s in enumerate(sim.states()):
                state_pubs[i].put(s)
            clock_pub.put(SimClock(header=Header(src="sim", seq=k, stamp=sim.t), k=k, t=sim.t))
            if lockstep:
                got = self._collect(
                    cmds, k, agents, cfg.sim.lockstep_timeout_s, lambda i: state_pubs[i].put(sim.states()[i])
                )
            else:
                rate.sleep()
                fresh: set[int] = set()  # UAVs whose command arrived in this tick's drain
                for _, c, _ in cmds.drain():
                    if not 0 <= c.uav < M:
                        sim.reject(None, f"uav {c.uav} is not in this swarm of {M}")
                    elif c.k > sim.k:
                        sim.reject(c.uav, f"made for tick {c.k}, ahead of the sim at tick {sim.k}")
                    elif c.uav in latest and c.k <= latest[c.uav].k:
                        self.skipped += 1  # older than the one held
                    else:
                        self.skipped += c.uav in fresh  # superseded within this drain, never used
                        latest[c.uav] = c  # newest by its tick; the sim ages it
                        fresh.add(c.uav)
                got = latest
            sim.step(got, self._lost(agents))
        logs.set_sim_time(sim.t)
        if cmds.decode_errors:
            log.warning("dropped %d malformed commands (last: %s)", cmds.decode_errors, cmds.last_error)
        log.info(
            "done at tick %d: %d held commands, %d UAV-ticks in the position-hold failsafe, %d clamped and %d"
            " rejected commands; announcing the end",
            sim.k,
            sim.held,
            sim.failsafe_ticks,
            sim.clamped,
            sim.rejected,
        )
        if cmds.src_mismatch:
            log.warning("dropped %d commands whose sender did not match their key", cmds.src_mismatch)
        for part in sim_reports(sim, os.getpid(), cmds.decode_errors, self.skipped, cmds.overwritten,
                                cmds.src_mismatch):  # fmt: skip
            report_pub.put(part)
        ctrl_pub.put(
            RunControl(
                header=Header(src="sim", seq=1, stamp=sim.t), event="done", k=sim.k, t=sim.t, pid=os.getpid()
            )
        )
        time.sleep(0.2)  # let 'done' reach everyone before the session closes
        conf.close()
        token.undeclare()
        self.held = sim.held
        log.info("shutting down")
        return 0

    def _lost(self, agents) -> set[int]:
        """UAVs whose agent token was alive once and is gone now."""
        return self._note_live(_uavs(agents.alive(), self.sim.n_uav))

    def _note_live(self, live: set[int]) -> set[int]:
        """Notes the UAVs whose agent token is alive now; returns those seen before and gone now."""
        self._seen |= live
        return self._seen - live

    def _collect(self, cmds, k: int, agents, timeout: float, republish) -> dict[int, Command]:
        """Commands for tick k from every live agent, or whatever arrived before the timeout; waits for gone
        agents that the launcher restarts (``republish(i)`` sends UAV i's state again when it is back)."""
        got: dict[int, Command] = {}
        deadline = time.monotonic() + timeout
        M, next_live, live = self.sim.n_uav, 0.0, set()
        restarts = self.cfg.launch.restart == "on-failure"
        rejoin_s = self._rejoin_s
        while True:
            for _, c, _ in cmds.drain():
                if c.k == k and 0 <= c.uav < M:
                    got[c.uav] = c
                elif c.k > k or not 0 <= c.uav < M:  # older ones are late answers: dropped
                    self.sim.reject(c.uav if 0 <= c.uav < M else None, f"uav {c.uav} tick {c.k} at tick {k}")
            if len(got) == M:
                return got
            now = time.monotonic()
            if now >= next_live:  # liveliness changes rarely: look every ~10 ms
                live = _uavs(agents.alive(), M)
                next_live = now + 0.01
                if restarts:
                    self._track_restarts(self._note_live(live), live, now, republish)
            waiting = [i for i, t0 in self._gone_at.items() if now - t0 < rejoin_s] if restarts else []
            if waiting:
                deadline = max(deadline, min(self._gone_at[i] for i in waiting) + rejoin_s)
            if (live and live <= set(got) and not waiting) or now > deadline:
                return got
            cmds.wait(min(0.01, max(deadline - now, 0.0)))  # blocks until a command arrives: no polling

    def _track_restarts(self, gone: set[int], live: set[int], now: float, republish) -> None:
        """Notes agents that went (``gone``: seen before, token gone) and sends the state again to those back."""
        for i in gone - set(self._gone_at):
            self._gone_at[i] = now
            log.warning("uav%d: agent gone; waiting up to %.0f s for its restart (sim time stands still)", i,
                        self._rejoin_s)  # fmt: skip
        for i in live & set(self._gone_at):
            log.info("uav%d: agent back after %.1f s; it rejoins at this tick", i, now - self._gone_at.pop(i))
            republish(i)


def _uavs(tokens: set[str], n_uav: int) -> set[int]:
    """UAV indices ``0 <= i < n_uav`` of agent liveliness keys ``.../alive/agent/uav<i>`` (anything else,
    e.g. a stray token for a UAV not in this swarm, is ignored: it must not stall lockstep)."""
    out = set()
    for key in tokens:
        tail = key.rsplit("/uav", 1)[-1] if "/uav" in key else ""
        if tail.isascii() and tail.isdigit() and int(tail) < n_uav:
            out.add(int(tail))
    return out


def sim_reports(
    sim: Simulator,
    pid: int,
    decode_errors: int = 0,
    skipped: int = 0,
    overwritten: int = 0,
    src_mismatch: int = 0,
) -> list[SimReport]:
    """``sim``'s counters as :class:`SimReport` parts of at most ``SIM_REPORT_PART_UAVS`` UAVs each."""
    uavs = sim.report()
    chunks = [uavs[i : i + SIM_REPORT_PART_UAVS] for i in range(0, len(uavs), SIM_REPORT_PART_UAVS)] or [[]]
    return [
        SimReport(
            header=Header(src="sim", seq=n, stamp=sim.t),
            pid=pid,
            ticks=sim.k,
            part=n,
            parts=len(chunks),
            uavs=chunk,
            held=sim.held,
            failsafe_ticks=sim.failsafe_ticks,
            clamped=sim.clamped,
            rejected=sim.rejected,
            decode_errors=decode_errors,
            commands_skipped=skipped,
            overwritten=overwritten,
            src_mismatch_dropped=src_mismatch,
        )
        for n, chunk in enumerate(chunks)
    ]
