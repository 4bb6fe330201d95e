"""``python -m sim.mavlink [--n 3] [--flavour px4|ardupilot] ...``: N simulated MAVLink autopilots, standalone.

UAV i starts on the ground, disarmed, at ``(i * spacing, 0, 0)`` world ENU, and sends to
``127.0.0.1:(remote_base + i)`` (PX4 SITL's 14540 + i by default) from local port ``bind_base + i`` (0: any
free port). Runs until SIGINT / SIGTERM (or ``--duration`` seconds), then prints one JSON line of per-UAV
counters to stdout.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from sim.mavlink.fleet import REMOTE_BASE, Fleet
from swarmrt import logs
from swarmrt.procargs import Stop, die_with_parent


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim.mavlink", description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1, help="number of UAVs")
    ap.add_argument("--flavour", choices=("px4", "ardupilot"), default="px4")
    ap.add_argument("--remote-base", type=int, default=REMOTE_BASE, help="UAV i sends to 127.0.0.1:BASE+i")
    ap.add_argument("--bind-base", type=int, default=0, help="UAV i binds BASE+i (0: any free port)")
    ap.add_argument("--sysid-base", type=int, default=1, help="UAV i is system BASE+i")
    ap.add_argument("--spacing", type=float, default=2.0, help="metres between start positions (east)")
    ap.add_argument("--dt", type=float, default=0.01, help="tick [s]")
    ap.add_argument("--disturbances", default="none", help="disturbance preset (none, moderate, ...)")
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    ap.add_argument("--log-level", default="INFO")
    a = ap.parse_args(argv)
    logs.setup(a.log_level, role="sim.mavlink")
    stop = Stop()
    homes = np.array([[i * a.spacing, 0.0, 0.0] for i in range(a.n)])
    fleet = Fleet(
        homes,
        a.flavour,
        remotes=[("127.0.0.1", a.remote_base + i) for i in range(a.n)],
        bind_ports=[a.bind_base + i if a.bind_base else 0 for i in range(a.n)],
        sysids=[a.sysid_base + i for i in range(a.n)],
        dt=a.dt,
        disturbances=a.disturbances,
    )
    with fleet:
        fleet.run(stop, a.duration)
    stop.disarm()
    report = [
        {"uav": ap_.uav, **ap_.counts, **{f"link_{k}": v for k, v in e.counts.items()}}
        for ap_, e in zip(fleet.autopilots, fleet.endpoints, strict=True)
    ]
    print(json.dumps({"overruns": fleet.overruns, "per_uav": report}), flush=True)
    return 0


if __name__ == "__main__":
    die_with_parent()
    sys.exit(main())
