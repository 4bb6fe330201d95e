"""Supervisor (ground-station) process: subscribes to everything, computes formation metrics live, prints a
status line, and records the run folder *while the run goes*, so a killed supervisor loses at most the last
~2 s (see :mod:`swarmrt.run.recorder`):

* ``ticks.csv``: rows appended per tick and flushed every ``supervisor.flush_every_s`` (1 s);
* ``metrics.json``: rewritten atomically every ``supervisor.checkpoint_every_s`` (2 s) with ``status``
  ``running``, and at the end with ``complete`` or ``aborted`` and the ``verdict`` (:mod:`swarmrt.run.report`);
* both periods count in wall time and in sim time, whichever comes first (lockstep can run 10x faster
  than the wall clock), so the loss is bounded on both clocks;
* the plots at the end (``swarmrt report RUN_DIR`` rebuilds them for a partial run).
* ``run.mcap`` (``supervisor.mcap``, :mod:`swarmrt.run.mcaplog`): poses, plans, links, metrics, logs and the
  wire messages, chunks flushed with ``ticks.csv``; the same channels live over the Foxglove WebSocket
  protocol with ``supervisor.live_port`` (:mod:`swarmrt.run.live`).

Started on a folder that already has a ``ticks.csv`` (a restarted supervisor, same ``--out``), it resumes:
appends after the recorded ticks, and the metrics cover all of them.

It declares its *ready* token only after all its subscriptions exist, and the sim waits for it, so it
sees tick 0. It counts the agents by their liveliness tokens (and logs one going or coming back), obeys
``RunControl`` only through :func:`swarmrt.runcontrol.trusted_control` (rejections counted), and ends when
the sim's ``RunControl(done)`` and every agent's final report arrived (or ``supervisor.final_timeout_s``
passed), when it is stopped (SIGTERM/SIGINT), or ``final_timeout_s`` after the sim's token vanished
without a ``done`` (status ``aborted``). Exit code: 0, or 4 when the run is incomplete.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
import time
from pathlib import Path

import numpy as np

from bus_schemas import (
    AgentReport,
    AgentStatus,
    DroneState,
    EStop,
    FormationMetrics,
    Header,
    ModeRequest,
    PlanBroadcast,
    RunControl,
    SimReport,
    keys,
)
from swarmrt import logs
from swarmrt.bus import Bus
from swarmrt.config import RunConfig, dump_config
from swarmrt.configgate import BEACON_S, Announcement, drifted
from swarmrt.fileio import atomic_write_json, atomic_write_text
from swarmrt.fingerprint import config_fingerprint
from swarmrt.procargs import ProcessArgs, Stop, add_common, die_with_parent, resolve
from swarmrt.run.mcaplog import McapLog, next_path
from swarmrt.run.recorder import Recorder
from swarmrt.run.report import assemble, gaps, judge
from swarmrt.run.runlog import METRICS_JSON, write_run_folder
from swarmrt.runcontrol import ControlSource, trusted_control
from swarmrt.security.src import src_matches
from swarmrt.timesync import TimeServer, clock_section, correct_link_latency

log = logging.getLogger("swarmrt.run.supervisor")  # not __name__: it runs as __main__
ALIVE_EVERY_S = 0.005  # liveliness is looked at this often (wall; a drain of its ring, cheap)
WAIT_S = 0.01  # the loop sleeps at most this long without a sample (liveliness, flushes and prints run then)


class Supervisor:
    def __init__(self, cfg: RunConfig, bus: Bus, out_dir: Path) -> None:
        self.cfg, self.bus, self.out = cfg, bus, Path(out_dir)
        self.scenario = cfg.build_scenario()
        self.M, self.K = self.scenario.n_uav, cfg.steps
        self.reports: dict[int, AgentReport] = {}
        self.statuses: dict[int, AgentStatus] = {}
        self._clock_warned: set[int] = set()  # agents whose host clock is off by more than timesync.WARN_MS
        self._fingerprint = config_fingerprint(cfg)  # the swarm's reference (swarmrt.configgate)
        try:
            self._tls = bool(bus.tls_only())
        except Exception as exc:  # metrics only: never a reason not to record the run
            log.debug("cannot tell whether the session is TLS-only: %s", exc)
            self._tls = False
        self.config_mismatches: dict[str, str] = {}  # process -> the other fingerprint it announced
        self.sim_report: dict[int, SimReport] = {}  # the sim's final report, by part
        self.ctrl = ControlSource.from_env()
        self.previous = self._previous_metrics()
        if self.ctrl.pid is None and self.previous:  # a restarted supervisor: the sim did not restart
            sim = [p for p in self.previous.get("processes", []) if p.get("role") == "sim"]
            self.ctrl.pid = sim[0]["pid"] if sim else None
        self.rec = Recorder(cfg, self.out, self.scenario)
        self.mcap = self._mcap(cfg)
        if not (self.out / "config.yaml").exists():  # started by hand: what `swarmrt report` rebuilds from
            atomic_write_text(self.out / "config.yaml", dump_config(cfg))
        self.sim_pid: int | None = self.ctrl.pid
        self.alive: set[int] = set()  # UAVs whose agent's liveliness token is up
        self.events: list[dict] = []  # liveliness changes: who, event (up/gone/back), t_s
        self.sim_alive = False
        self._tokens: set[str] = set()  # the live tokens' keys last looked at
        self.decode_errors = 0
        self.src_mismatch = 0  # messages whose header.src did not match their key (all its subscriptions)
        self.overwritten = 0  # samples lost to full receive rings (all its subscriptions)
        self.wall0 = time.monotonic()
        self.done_at: float | None = None
        self.done_k = -1  # the tick the sim's 'done' named (K: it ran to the end; less: it was stopped)
        self.wall_s: float | None = None

    def _mcap(self, cfg: RunConfig) -> McapLog | None:
        """run.mcap (``supervisor.mcap``) and the live view (``supervisor.live_port``), or None for neither."""
        sc, live = cfg.supervisor, None
        if sc.live_port is not None:
            from swarmrt.run.live import LiveView  # foxglove-sdk only for a live view

            live = LiveView(sc.live_host, sc.live_port)
        if not sc.mcap and live is None:
            return None
        return McapLog(next_path(self.out) if sc.mcap else None, cfg, self.scenario, live=live)

    # compatibility with callers that set the arrays directly (tests)
    @property
    def pos(self) -> np.ndarray:
        return self.rec.pos

    @property
    def t(self) -> np.ndarray:
        return self.rec.t

    def _previous_metrics(self) -> dict:
        try:
            m = json.loads((self.out / METRICS_JSON).read_text())
        except (OSError, ValueError):
            return {}
        return m if isinstance(m, dict) else {}

    def run(self, stop=None) -> int:
        bus, sw, sc = self.bus, self.cfg.swarm, self.cfg.supervisor
        arrived = threading.Event()  # any subscription's sample wakes the loop: no polling
        chk = src_matches  # header.src must match the key: mismatches dropped and counted
        states = bus.subscribe(keys.all_states(sw), DroneState, capacity=64 * self.M, wake=arrived, check=chk)
        status = bus.subscribe(
            keys.all_statuses(sw), AgentStatus, capacity=16 * self.M, wake=arrived, check=chk
        )
        reports = bus.subscribe(
            keys.all_reports(sw), AgentReport, capacity=2 * self.M, wake=arrived, check=chk
        )
        control = bus.subscribe(keys.control(sw), RunControl, capacity=8, wake=arrived, check=chk)
        sim_report = bus.subscribe(keys.sim_report(sw), SimReport, capacity=256, wake=arrived, check=chk)
        metrics_pub = bus.publisher(keys.metrics(sw))
        tokens = bus.liveliness(keys.all_alive(sw))
        subs = [states, status, reports, control, sim_report]
        mc = self.mcap  # run.mcap: these only for it (not waking the loop), every message on its channel
        if mc is not None:
            plans = bus.subscribe(keys.all_plans(sw), PlanBroadcast, capacity=16 * self.M, check=chk)
            requests = [bus.subscribe(keys.mode(sw), ModeRequest, capacity=64, check=chk),
                        bus.subscribe(keys.estop(sw), EStop, capacity=64)]  # fmt: skip
        token = bus.declare_token(keys.alive(sw, "supervisor", "supervisor"))
        conf = Announcement(bus, self.cfg, "supervisor", beacon_s=BEACON_S)  # the reference config
        clock_ref = TimeServer(bus, sw)  # the reference clock: answers the agents' pings
        ready = bus.declare_token(keys.alive(sw, "ready", "supervisor"))
        live = self.rec.live
        now = time.monotonic()
        next_print = next_alive = 0.0
        next_flush, next_ckpt = now + sc.flush_every_s, now  # a first checkpoint at once: status running
        sim_flush = sim_ckpt = 0.0  # sim time [s] of the last flush / checkpoint (lockstep outruns the wall)
        sim_gone_at: float | None = None
        log.info(
            "start-up: swarm=%s n_uav=%d ticks=%d out=%s pid=%d%s; ready, waiting for the sim",
            sw, self.M, self.K, self.out, os.getpid(),
            f" (resumed after {self.rec.resumed} recorded ticks)" if self.rec.resumed else "",
        )  # fmt: skip
        while not (stop is not None and stop.requested):
            arrived.clear()  # before the drains: a sample arriving during them sets it again
            for key, s, wall in states.drain(wall=True):
                self.rec.add(s.k, s.uav, s.t, s.pos, wall)
                if mc is not None:
                    mc.state(key, s)
            if self.rec.advance():
                logs.set_sim_time(live.t)
                if mc is not None:
                    mc.tick(live.t, self.rec.pos[self.rec.next_k - 1], live.snapshot())
            for key, st, _ in status.drain():
                self._on_status(st)
                if mc is not None:
                    mc.status(key, st)
            for key, r, _ in reports.drain():
                if 0 <= r.uav < self.M:
                    self.reports[r.uav] = r
                if mc is not None:
                    mc.wire(key, r)
            for key, c, _ in control.drain():
                self._control(c)
                if mc is not None:
                    mc.control(key, c)
            for key, sr, _ in sim_report.drain():
                self.sim_report[sr.part] = sr
                if mc is not None:
                    mc.sim_report(key, sr)
            if mc is not None:
                self._record_mcap(mc, plans, requests)
            now = time.monotonic()
            if now >= next_alive or (now >= next_print and live.ticks):  # fresh before a status line
                next_alive = now + ALIVE_EVERY_S
                up = tokens.alive()
                if up != self._tokens:
                    self._tokens = up
                    self._liveliness(up)
                if self.sim_alive or self.done_at is not None:
                    sim_gone_at = None
                elif sim_gone_at is None and any(e["who"] == "sim" for e in self.events):
                    sim_gone_at = now
            t_sim = live.t if live.ticks else 0.0
            if now >= next_flush or t_sim - sim_flush >= sc.flush_every_s:
                sync = now >= next_flush  # fsync on the wall-clock cadence only
                next_flush, sim_flush = (now + sc.flush_every_s if sync else next_flush), t_sim
                self.rec.flush(sync)
                if mc is not None:
                    mc.flush(sync)
            if now >= next_ckpt or t_sim - sim_ckpt >= sc.checkpoint_every_s:
                next_ckpt, sim_ckpt = now + sc.checkpoint_every_s, t_sim
                self._tally(subs)
                self._checkpoint("running")
            if now >= next_print and live.ticks:
                next_print = now + sc.print_every_s
                print(f"[supervisor] {live.status_line()}{self._agents_line()}", flush=True)
                self._publish(metrics_pub)
            if self.done_at is not None and (
                len(self.reports) == self.M or now - self.done_at > sc.final_timeout_s
            ):
                break
            if sim_gone_at is not None and now - sim_gone_at > sc.final_timeout_s:
                log.error(
                    "the sim is gone (no liveliness for %g s) and never announced the end", sc.final_timeout_s
                )
                break
            arrived.wait(WAIT_S)
        if stop is not None and stop.requested:
            log.warning("stop requested (signal): writing what arrived so far")
        if stop is not None and hasattr(stop, "disarm"):
            stop.disarm()  # the loop has ended: finish writing, however long the plots take
        for key, s, wall in states.drain(wall=True):
            self.rec.add(s.k, s.uav, s.t, s.pos, wall)
            if mc is not None:
                mc.state(key, s)
        self.rec.advance(final=True)
        for key, sr, _ in sim_report.drain():
            self.sim_report[sr.part] = sr
            if mc is not None:
                mc.sim_report(key, sr)
        if mc is not None:
            self._record_mcap(mc, plans, requests)
        self._tally(subs)
        rc = self._write(self.decode_errors, self._wall())
        ready.undeclare()
        conf.close()
        clock_ref.close()
        token.undeclare()
        tokens.close()
        log.info("shutting down (exit %d)", rc)
        return rc

    def _record_mcap(self, mc: McapLog, plans, requests) -> None:
        """Into run.mcap: the plans and mode requests / e-stops waiting, and the new liveliness events."""
        for key, p, _ in plans.drain():
            mc.plan(key, p)
        for sub in requests:
            for key, r, _ in sub.drain():
                mc.request(key, r)
        mc.events(self.events)

    def _tally(self, subs) -> None:
        """Its subscriptions' counters: malformed samples dropped, samples lost to full rings."""
        self.decode_errors = sum(s.decode_errors for s in subs)
        self.overwritten = sum(s.overwritten for s in subs)
        self.src_mismatch = sum(s.src_mismatch for s in subs)

    def _on_status(self, st: AgentStatus) -> None:
        """Keeps each agent's newest heartbeat; logs (and records as an event) an agent losing its vehicle."""
        before = self.statuses.get(st.uav)
        if before is not None and st.k < before.k and st.header.epoch == before.header.epoch:
            return  # an older heartbeat of the same agent, overtaken on the bus
        was_lost = before is not None and before.vehicle_lost
        if st.vehicle_lost != was_lost:
            event = "vehicle_lost" if st.vehicle_lost else "vehicle_back"
            log.log(logging.ERROR if st.vehicle_lost else logging.INFO, "uav%d reports %s", st.uav,
                    "its vehicle lost: it is not commanding" if st.vehicle_lost else "its vehicle back")  # fmt: skip
            self.events.append({"who": f"uav{st.uav}", "event": event, "t_s": self._t_now()})
        self.statuses[st.uav] = st

    def _control(self, c: RunControl) -> None:
        if not trusted_control(c, self.ctrl):
            return
        self.sim_pid = self.ctrl.pid
        if c.event == "start":
            self.wall0 = time.monotonic()  # wall time counts from tick 0, not from process start-up
            log.info("sim (pid %d) started the run", c.pid)
        elif c.event == "done" and self.done_at is None:
            self.done_at, self.done_k = time.monotonic(), c.k
            self.wall_s = self.done_at - self.wall0
            log.info(
                "sim done at tick %d; waiting up to %g s for %d final reports",
                c.k, self.cfg.supervisor.final_timeout_s, self.M - len(self.reports),
            )  # fmt: skip

    def _liveliness(self, keys_up: set[str]) -> None:
        """Update the agents (and the sim) that are up from the live tokens; log and record changes."""
        for name, fp in drifted(keys_up, self._fingerprint).items():  # refused by the sim / themselves
            if self.config_mismatches.get(name) != fp:
                self.config_mismatches[name] = fp
                log.error("%s loaded another config (fingerprint %s, ours %s): it is refused before take-off; "
                          "its log names the keys", name, fp, self._fingerprint)  # fmt: skip
        up, sim = set(), False
        for key in keys_up:
            try:
                role, ident = keys.parse_alive(key)
            except ValueError:
                continue
            if (
                role == "agent"
                and ident.startswith("uav")
                and ident[3:].isdigit()
                and int(ident[3:]) < self.M
            ):
                up.add(int(ident[3:]))
            sim |= role == "sim" and ident == "sim"
        ended = self.done_at is not None
        for uav in sorted(up ^ self.alive):
            seen = any(e["who"] == f"uav{uav}" for e in self.events)
            event = ("back" if seen else "up") if uav in up else "gone"
            self.events.append({"who": f"uav{uav}", "event": event, "t_s": self._t_now()})
            n = len(up)
            if event == "gone" and not ended:
                log.warning(
                    "uav%d is gone (its liveliness token vanished); agents alive %d/%d", uav, n, self.M
                )
            elif event == "back":
                log.warning("uav%d is back; agents alive %d/%d", uav, n, self.M)
            else:
                log.debug("uav%d %s; agents alive %d/%d", uav, event, n, self.M)
        if sim != self.sim_alive:
            seen = any(e["who"] == "sim" for e in self.events)
            event = ("back" if seen else "up") if sim else "gone"
            self.events.append({"who": "sim", "event": event, "t_s": self._t_now()})
            if event != "up" and not ended:
                log.warning("the sim is %s (liveliness)", event)
        self.alive, self.sim_alive = up, sim

    def _t_now(self) -> float | None:
        t = self.rec.live.t
        return float(t) if np.isfinite(t) else None

    def _agents_line(self) -> str:
        """Agents alive (liveliness), then link loss, deadline misses, decode errors and stale neighbours
        from the latest heartbeats."""
        line = f" | agents alive {len(self.alive)}/{self.M}"
        st = self.statuses.values()
        if not st:
            return line
        recv = sum(s.plans_received for s in st)
        drop = sum(s.plans_dropped_injected for s in st)
        return (
            f"{line} | plans dropped {drop}/{recv} ({100.0 * drop / max(recv, 1):.0f}%)"
            f" dl-miss {sum(s.deadline_misses for s in st)} decode-err {sum(s.decode_errors for s in st)}"
            f" stale {sum(s.neighbours_stale for s in st)}"
        )

    def _publish(self, pub) -> None:
        snap = self.rec.live.snapshot()
        if all(np.isfinite([snap["formation_err_now"], snap["tracking_err_now"], snap["min_sep"]])):
            pub.put(
                FormationMetrics(
                    header=Header(src="supervisor", seq=self.rec.live.ticks, stamp=float(snap["t"])),
                    t=float(snap["t"]),
                    formation_err_m=float(snap["formation_err_now"]),
                    tracking_err_m=float(snap["tracking_err_now"]),
                    min_separation_m=float(snap["min_sep"]),
                )
            )

    def _ref(self, times: np.ndarray) -> np.ndarray:
        """Reference positions (K, M, 3) at ``times``."""
        return self.rec.ref(times)

    def _wall(self) -> float:
        return self.wall_s if self.wall_s is not None else time.monotonic() - self.wall0

    def _status(self) -> str:
        return "complete" if self.done_at is not None and self.done_k >= self.K else "aborted"

    def _metrics(self, status: str, decode_errors: int, wall_s: float) -> dict:
        """metrics.json as of now (``status`` running, complete or aborted), with its verdict."""
        form = self.rec.form_metrics()
        n_ok = int(self.rec.complete.sum())
        procs = [{"role": "supervisor", "id": "supervisor", "pid": os.getpid()}]
        if self.sim_pid is not None:
            procs.append({"role": "sim", "id": "sim", "pid": self.sim_pid})
        procs += [{"role": "agent", "id": uav, "pid": r.pid} for uav, r in sorted(self.reports.items())]
        restarts = int(self.previous.get("supervisor_restarts", 0)) + 1 if self.previous else 0
        m = assemble(
            form,
            self.cfg.nmpc.d_min,
            self.reports,
            procs,
            n_ok * self.cfg.nmpc.dt,
            wall_s,
            decode_errors,
            sim_report=[self.sim_report[p] for p in sorted(self.sim_report)] or None,
            extra={
                "ticks_recorded": n_ok,
                "ticks_expected": self.K,
                "ticks_partial": self.rec.partial_ticks,
                "tick_gaps": self.rec.gaps(),
                "clock": self.cfg.clock,
                "status": status,
                "agents_alive": len(self.alive),
                "liveliness_events": list(self.events),
                "control_rejected": self.ctrl.rejected,
                "control_rejected_reasons": list(self.ctrl.reasons),
                "supervisor_restarts": restarts,
                "supervisor_bus_overwritten": self.overwritten,
                "security": self._security(),
                "config_fingerprint": self._fingerprint,
                "config_mismatches": dict(self.config_mismatches),
                "host_clocks": clock_section(self.statuses, self._clock_warned),
                "wall_clock": self.rec.wall_clock(),
                "vehicle": self._vehicle(),
            },
        )
        correct_link_latency(m["links"], self.statuses)
        return judge(m, self.cfg)

    def _security(self) -> dict:
        """``metrics.json``'s ``security``: whether the bus ran over mTLS with the router's ACL (from the
                config), and ``src_mismatch_dropped``, messages dropped because ``header.src`` did not match their key,
                summed over this supervisor, the sim's report and the agents' reports that arrived. The launcher adds
                the router's ``refused_links`` and ``denied_messages`` at the end of a secure run. A supervisor deployed by
        hand reports ``tls`` from its own session (only ``tls/`` endpoints) and ``acl`` as None: the ACL is in the
        router's config, which it cannot see."""
        sim = self.sim_report.get(0)
        drops = self.src_mismatch + (sim.src_mismatch_dropped if sim is not None else 0)
        drops += sum(r.src_mismatch_dropped for r in self.reports.values())
        on = self.cfg.security.enabled
        return {"tls": on or self._tls, "acl": True if on else None, "src_mismatch_dropped": drops}

    def _vehicle(self) -> dict:
        """``metrics.json``'s ``vehicle``: ``backend``, ``flavour`` (MAVLink only) and ``per_uav`` (``"uav0"``
        ...: ``agent``, the vehicle's counters from the agent's final report, and ``autopilot``, those of the
        simulated autopilot from the sim's report; each absent where it sent none)."""
        v = self.cfg.vehicle
        per: dict[str, dict] = {}
        for uav, r in sorted(self.reports.items()):
            if r.vehicle_counts:
                per.setdefault(f"uav{uav}", {})["agent"] = dict(r.vehicle_counts)
        for part in sorted(self.sim_report):
            for u in self.sim_report[part].uavs:
                if u.autopilot:
                    per.setdefault(f"uav{u.uav}", {})["autopilot"] = dict(u.autopilot)
        out = {"backend": v.backend, "per_uav": dict(sorted(per.items(), key=lambda kv: int(kv[0][3:])))}
        return out | ({"flavour": v.flavour} if v.backend == "mavlink" else {})

    def _checkpoint(self, status: str) -> dict:
        m = self._metrics(status, self.decode_errors, self._wall())
        atomic_write_json(self.out / METRICS_JSON, m)
        return m

    def _write(self, decode_errors: int, wall_s: float) -> int:
        """Final metrics.json (verdict included), the last rows of ticks.csv and the plots; returns the
        exit code (4: incomplete)."""
        self.rec.close()
        metrics = self._metrics(self._status(), decode_errors, wall_s)
        if self.mcap is not None:
            self.mcap.close(metrics)
            n = sum(self.mcap.counts.values())
            log.info("recorded %d messages (%s)", n, self.mcap.path or "live view only")
        t, pos, ref = self.rec.arrays()
        write_run_folder(
            self.out,
            t=t,
            pos=pos,
            ref=ref,
            pairs=None,
            d_ref=self.rec.d_ref,
            metrics=metrics,
            d_min=self.cfg.nmpc.d_min,
            plots=bool(t.size),
            ticks=False,
        )
        missing = gaps(metrics, n_uav=self.M, expected_ticks=self.K)
        log.log(
            logging.WARNING if metrics["verdict"] != "ok" else logging.INFO,
            "wrote %s/metrics.json: verdict %s (%s)", self.out, metrics["verdict"], metrics["verdict_reason"],
        )  # fmt: skip
        if not t.size:
            log.warning("no complete tick was received; wrote %s/metrics.json without plots", self.out)
        return 4 if missing else 0


def main(pa: ProcessArgs, out: Path) -> int:
    stop = Stop()
    with Bus(pa.bus) as bus:
        return Supervisor(pa.cfg, bus, out).run(stop)


def cli(argv: list[str] | None = None, prog: str = "python -m swarmrt.run.supervisor") -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The supervisor (ground station): records the run into --out (ticks.csv, metrics.json, "
        "run.mcap, plots), judges it (verdict) and is the reference of the swarm's config fingerprint: a "
        "process whose config differs is refused before take-off. Exits 4 when the run is incomplete.",
    )
    add_common(parser)
    parser.add_argument("--out", type=Path, required=True, help="run folder to write (resumed if it has one)")
    ns = parser.parse_args(argv)
    return main(resolve(ns, role="supervisor"), ns.out)


if __name__ == "__main__":
    die_with_parent()
    sys.exit(cli())
