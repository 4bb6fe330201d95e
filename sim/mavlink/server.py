"""The sim process with ``vehicle.backend: mavlink``: the UAVs are MAVLink autopilots, the bus carries the truth.

The fleet (:class:`sim.mavlink.fleet.Fleet`: one endpoint per UAV, flavour ``vehicle.flavour``, homes on the
ground, disarmed) starts ticking at construction, before the run starts, so the agents can take off to
their start positions over MAVLink and only then declare themselves ready. The agents command their
autopilots over MAVLink only; nothing comes back over the bus. On the bus, in real time at ``nmpc.dt``, this
process publishes what :class:`sim.server.SimServer` publishes (the supervisor cannot tell the difference):
the liveliness token, ``RunControl(start)`` once everyone is ready, each tick's true ``DroneState`` (fleet
snapshot: tick k, t = k dt) and ``SimClock`` (which the MAVLink agents take their tick from), and at the end
the ``SimReport`` (per UAV: offboard-loss failsafes as failsafe entries, their time and worst drift, and
refused setpoints and mode requests as ``rejected``; every counter of the autopilot in ``autopilot``) and
``RunControl(done)``.
"""

from __future__ import annotations

import logging
import os
import time

from bus_schemas import Header, RunControl, SimClock, SimReport, SimUavReport, keys
from sim.core import drone_states
from sim.mavlink.standalone import fleet_for
from swarmrt import logs
from swarmrt.bus import Bus
from swarmrt.clock import Rate
from swarmrt.config import RunConfig
from swarmrt.configgate import Announcement, SimGate

log = logging.getLogger(__name__)


class MavlinkSimServer:
    def __init__(self, cfg: RunConfig, bus: Bus) -> None:
        self.cfg, self.bus = cfg, bus
        if cfg.clock != "realtime":
            raise ValueError(
                "vehicle.backend: mavlink needs clock: realtime (autopilots run on the wall clock)"
            )
        self.fleet = fleet_for(cfg).start()

    def run(self, stop=None) -> int:
        from sim.server import wait_ready  # the bus sim's start-up rule, shared

        cfg, bus, fleet = self.cfg, self.bus, self.fleet
        sw, M, dt = cfg.swarm, fleet.n, cfg.nmpc.dt
        log.info("start-up: swarm=%s n_uav=%d %s MAVLink autopilots, dt=%g s, duration=%g s, pid=%d",
                 sw, M, cfg.vehicle.flavour, dt, cfg.duration_s, os.getpid())  # fmt: skip
        rate = None
        try:
            token = bus.declare_token(keys.alive(sw, "sim", "sim"))
            state_pubs = [bus.publisher(keys.state(sw, i), priority="real_time") for i in range(M)]
            clock_pub = bus.publisher(keys.clock(sw), priority="data_high")
            ctrl_pub = bus.publisher(keys.control(sw), block=True)
            report_pub = bus.publisher(keys.sim_report(sw), block=True)
            conf = Announcement(bus, cfg, "sim")  # the config fingerprint gate, as the bus sim's
            gate = SimGate(bus, cfg, conf)
            wait_ready(bus, sw, M, cfg.sim.startup_timeout_s, stop, gate)
            gate.close()
            ctrl_pub.put(RunControl(header=Header(src="sim", seq=0, stamp=0.0), event="start", k=0, t=0.0,
                                    pid=os.getpid()))  # fmt: skip
            rate, k = Rate(dt), 0
            for k in range(cfg.steps):
                t = k * dt
                logs.set_sim_time(t)
                if stop is not None and stop.requested:
                    log.warning("stop requested (signal) at tick %d: ending the run early", k)
                    break
                x, acc = fleet.snapshot()
                for i, st in enumerate(drone_states(x, acc, k, t)):
                    state_pubs[i].put(st)
                clock_pub.put(SimClock(header=Header(src="sim", seq=k, stamp=t), k=k, t=t))
                rate.sleep()
            k_end = k + 1
            aps = fleet.autopilots
            uavs = [
                SimUavReport(
                    uav=a.uav,
                    failsafe_entries=a.counts["failsafes"],
                    failsafe_releases=0,
                    failsafe_time_s=a.fs_time_s,
                    failsafe_worst_drift_m=a.fs_worst_m,
                    held=0,
                    clamped=0,
                    rejected=a.counts["setpoints_rejected"] + a.counts["modes_rejected"],
                    autopilot={
                        **{k: float(v) for k, v in a.counts.items()},
                        "failsafe_time_s": a.fs_time_s,
                        "failsafe_worst_drift_m": a.fs_worst_m,
                        **{k: float(c) for k, c in e.signing_counts().items()},
                    },
                )  # fmt: skip
                for a, e in zip(aps, fleet.endpoints, strict=True)
            ]
            log.info("done at tick %d: %s", k_end, "; ".join(f"uav{a.uav} {a.counts}" for a in aps))
            report_pub.put(
                SimReport(
                    header=Header(src="sim", seq=0, stamp=k_end * dt),
                    pid=os.getpid(),
                    ticks=k_end,
                    part=0,
                    parts=1,
                    uavs=uavs,
                    held=0,
                    failsafe_ticks=int(sum(a.fs_time_s for a in aps) / dt),
                    clamped=0,
                    rejected=sum(u.rejected for u in uavs),
                    decode_errors=0,
                )  # fmt: skip
            )
            ctrl_pub.put(RunControl(header=Header(src="sim", seq=1, stamp=k_end * dt), event="done", k=k_end,
                                    t=k_end * dt, pid=os.getpid()))  # fmt: skip
            time.sleep(0.2)
            conf.close()
            token.undeclare()
        finally:
            fleet.close()  # the autopilots' counters once they took nothing more (what a dying agent sent)
            log.info("autopilots closed: %s", "; ".join(f"uav{a.uav} {a.counts}" for a in fleet.autopilots))
            log.info("tick overruns: bus loop %d of %d ticks at %g s, autopilots %d at %g s",
                     rate.overruns if rate is not None else 0, cfg.steps, dt, fleet.overruns, fleet.dt)  # fmt: skip
        log.info("shutting down")
        return 0
