"""Supervisor (ground-station) process: subscribes to everything, computes formation metrics live, prints a
status line, and at the end writes the run folder (``metrics.json``, ``ticks.csv``, plots).

It declares its *ready* token only after all its subscriptions exist, and the sim waits for it, so it
sees tick 0. The run ends when the sim publishes ``RunControl(done)`` and every agent's final report has
arrived (or ``supervisor.final_timeout_s`` passed).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time
from pathlib import Path

import numpy as np

from bus_schemas import AgentReport, AgentStatus, DroneState, FormationMetrics, Header, RunControl, keys
from swarmrt import logs
from swarmrt.bus import Bus
from swarmrt.config import RunConfig
from swarmrt.metrics import LiveMetrics
from swarmrt.procargs import ProcessArgs, Stop, add_common, die_with_parent, resolve
from swarmrt.run.report import assemble, formation_metrics
from swarmrt.run.runlog import write_run_folder

log = logging.getLogger("swarmrt.run.supervisor")  # not __name__: it runs as __main__


class Supervisor:
    def __init__(self, cfg: RunConfig, bus: Bus, out_dir: Path) -> None:
        self.cfg, self.bus, self.out = cfg, bus, Path(out_dir)
        self.scenario = cfg.build_scenario()
        self.M, self.K = self.scenario.n_uav, cfg.steps
        self.pos = np.full((self.K + 1, self.M, 3), np.nan)
        self.t = np.full(self.K + 1, np.nan)
        self.reports: dict[int, AgentReport] = {}
        self.statuses: dict[int, AgentStatus] = {}
        self.sim_pid: int | None = None

    def run(self, stop=None) -> int:
        bus, sw = self.bus, self.cfg.swarm
        states = bus.subscribe(keys.all_states(sw), DroneState, capacity=64 * self.M)
        status = bus.subscribe(keys.all_statuses(sw), AgentStatus, capacity=16 * self.M)
        reports = bus.subscribe(keys.all_reports(sw), AgentReport, capacity=2 * self.M)
        control = bus.subscribe(keys.control(sw), RunControl, capacity=8)
        metrics_pub = bus.publisher(keys.metrics(sw))
        subs = [states, status, reports, control]
        token = bus.declare_token(keys.alive(sw, "supervisor", "supervisor"))
        ready = bus.declare_token(keys.alive(sw, "ready", "supervisor"))
        d_ref = self.scenario.reference.d_ref()
        live = LiveMetrics(d_ref, skip=int(round(1.0 / self.cfg.nmpc.dt)))
        wall0, next_print, next_k, done_at, wall_s = time.monotonic(), 0.0, 0, None, None
        log.info(
            "start-up: swarm=%s n_uav=%d ticks=%d out=%s pid=%d; ready, waiting for the sim",
            sw,
            self.M,
            self.K,
            self.out,
            os.getpid(),
        )
        while not (stop is not None and stop.requested):
            for _, s, _ in states.drain():
                if 0 <= s.k <= self.K and 0 <= s.uav < self.M:
                    self.pos[s.k, s.uav], self.t[s.k] = s.pos, s.t
            while next_k <= self.K and np.all(np.isfinite(self.pos[next_k])):
                tk = self.t[next_k]
                live.update(tk, self.pos[next_k], self._ref(np.array([tk]))[0])
                logs.set_sim_time(float(tk))
                next_k += 1
            for _, st, _ in status.drain():
                self.statuses[st.uav] = st
            for _, r, _ in reports.drain():
                self.reports[r.uav] = r
            for _, c, _ in control.drain():
                self.sim_pid = c.pid
                if c.event == "start":
                    wall0 = time.monotonic()  # wall time counts from tick 0, not from process start-up
                    log.info("sim (pid %d) started the run", c.pid)
                if c.event == "done":
                    done_at = time.monotonic()
                    wall_s = done_at - wall0
                    log.info(
                        "sim done at tick %d; waiting up to %g s for %d final reports",
                        c.k,
                        self.cfg.supervisor.final_timeout_s,
                        self.M - len(self.reports),
                    )
            now = time.monotonic()
            if now >= next_print and live.ticks:
                next_print = now + self.cfg.supervisor.print_every_s
                print(f"[supervisor] {live.status_line()}{self._agents_line()}", flush=True)
                snap = live.snapshot()
                if all(np.isfinite([snap["formation_err_now"], snap["tracking_err_now"], snap["min_sep"]])):
                    metrics_pub.put(
                        FormationMetrics(
                            header=Header(src="supervisor", seq=live.ticks, stamp=float(snap["t"])),
                            t=float(snap["t"]),
                            formation_err_m=float(snap["formation_err_now"]),
                            tracking_err_m=float(snap["tracking_err_now"]),
                            min_separation_m=float(snap["min_sep"]),
                        )
                    )
            if done_at is not None and (
                len(self.reports) == self.M or now - done_at > self.cfg.supervisor.final_timeout_s
            ):
                break
            time.sleep(0.002 if done_at is None else 0.01)
        if stop is not None and stop.requested:
            log.warning("stop requested (signal): writing what arrived so far")
        for _, s, _ in states.drain():
            if 0 <= s.k <= self.K and 0 <= s.uav < self.M:
                self.pos[s.k, s.uav], self.t[s.k] = s.pos, s.t
        decode = sum(s.decode_errors for s in subs)
        self._write(decode, wall_s if wall_s is not None else time.monotonic() - wall0)
        ready.undeclare()
        token.undeclare()
        missing = sorted(set(range(self.M)) - set(self.reports))
        if missing:
            log.warning("no final report from UAV(s) %s", missing)
        if done_at is None:
            log.warning("the sim never announced the end of the run")
        rc = 0 if not missing and done_at is not None else 4
        log.info("shutting down (exit %d)", rc)
        return rc

    def _agents_line(self) -> str:
        """Link loss, deadline misses, decode errors and stale neighbours from the latest heartbeats."""
        st = self.statuses.values()
        if not st:
            return ""
        recv = sum(s.plans_received for s in st)
        drop = sum(s.plans_dropped_injected for s in st)
        return (
            f" | plans dropped {drop}/{recv} ({100.0 * drop / max(recv, 1):.0f}%)"
            f" dl-miss {sum(s.deadline_misses for s in st)} decode-err {sum(s.decode_errors for s in st)}"
            f" stale {sum(s.neighbours_stale for s in st)} agents {len(st)}/{self.M}"
        )

    def _ref(self, times: np.ndarray) -> np.ndarray:
        """Reference positions (K, M, 3) at ``times``."""
        return self.scenario.reference.ref_all(times)[0]

    def _write(self, decode_errors: int, wall_s: float) -> None:
        ok = np.all(np.isfinite(self.pos), axis=(1, 2))
        t, pos = self.t[ok], self.pos[ok]
        ref = self._ref(t)
        d_ref = self.scenario.reference.d_ref()
        form = formation_metrics(t, pos, ref, d_ref, self.cfg.nmpc.dt)
        procs = [{"role": "supervisor", "id": "supervisor", "pid": os.getpid()}]
        if self.sim_pid is not None:
            procs.append({"role": "sim", "id": "sim", "pid": self.sim_pid})
        procs += [{"role": "agent", "id": uav, "pid": r.pid} for uav, r in sorted(self.reports.items())]
        metrics = assemble(
            form,
            self.cfg.nmpc.d_min,
            self.reports,
            procs,
            float(ok.sum()) * self.cfg.nmpc.dt,
            wall_s,
            decode_errors,
            extra={"ticks_recorded": int(ok.sum()), "clock": self.cfg.clock},
        )
        write_run_folder(
            self.out,
            t=t,
            pos=pos,
            ref=ref,
            pairs=None,
            d_ref=d_ref,
            metrics=metrics,
            d_min=self.cfg.nmpc.d_min,
            plots=bool(ok.any()),
        )
        if not ok.any():
            log.warning("no complete tick was received; wrote %s/metrics.json without plots", self.out)
            return
        log.info(
            "wrote %s/metrics.json: formation RMSE %.4f m, tracking RMSE %.4f m, min separation %.3f m",
            self.out,
            form["formation_rmse_m"],
            form["tracking_rmse_m"],
            form["min_separation_m"],
        )


def main(pa: ProcessArgs, out: Path) -> int:
    stop = Stop()
    with Bus(pa.bus) as bus:
        return Supervisor(pa.cfg, bus, out).run(stop)


if __name__ == "__main__":
    die_with_parent()
    parser = argparse.ArgumentParser(
        prog="python -m swarmrt.run.supervisor", description="swarmrt supervisor"
    )
    add_common(parser)
    parser.add_argument("--out", type=Path, required=True, help="run folder to write")
    ns = parser.parse_args()
    sys.exit(main(resolve(ns, role="supervisor"), ns.out))
