"""The stamping hooks of ``swarmrt bench mavlink`` and its far ends, each its own process
(``python -m swarmrt.bench.mavlink_peer``).

:class:`StampedVehicle` (the agent's side, in the bench's process): :class:`MavlinkVehicle` plus the
``time.monotonic_ns`` at which each LOCAL_POSITION_NED became its newest (after the receiver thread stored it).

``autopilot``: one simulated UAV exactly as ``python -m sim.mavlink`` runs it (:class:`sim.mavlink.fleet.Fleet`,
one thread ticking at 100 Hz: drain the socket, inner loop, dynamics, telemetry), on the ground, disarmed, no
disturbances, sending to ``127.0.0.1:--remote``. Its endpoint is :class:`StampedEndpoint`, a subclass that
only adds ``CLOCK_MONOTONIC`` stamps (``time.monotonic_ns``): when ``recvfrom`` returned the datagram of each
SET_POSITION_TARGET_LOCAL_NED, when the handler had stored it in the autopilot (decoded and applied), and just
before each LOCAL_POSITION_NED is packed and sent. On SIGTERM it prints one JSON line of the stamps.

``bus``: the bus sim's side of UAV 0, as ``sim/server.py`` does it: the sim's liveliness token, its
``DroneState`` publisher (``real_time``) at ``--rate`` Hz and a ``Command`` subscription drained every tick
(counted); with ``--clock`` instead the swarm clock of a MAVLink run (``sim/mavlink/server.py``): one
``SimClock`` per tick (``data_high``). On SIGTERM it prints one JSON line of counts.

Both print ``READY`` on stdout once they can be talked to.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mav

from agents.mavlink_vehicle import MavlinkVehicle
from sim.mavlink.endpoint import Endpoint
from sim.mavlink.fleet import Fleet
from swarmrt import logs
from swarmrt.procargs import Stop, die_with_parent

SEQ_SCALE = 1e-3
"""The bench's setpoint number i travels as the setpoint's east position i * SEQ_SCALE [m] (LOCAL_NED y, a
float32 on the wire: exact to well below 0.5e-3 m up to i = 10^5)."""
SWARM = "benchmav"


class StampedVehicle(MavlinkVehicle):
    """:class:`MavlinkVehicle` plus the time [ns] each LOCAL_POSITION_NED became its newest; behaviour unchanged."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.exposed: list[tuple[int, int]] = []  # (time_boot_ms, ns); made before the threads start
        super().__init__(*args, **kwargs)

    def _on_message(self, t: str, m: Any) -> None:
        super()._on_message(t, m)
        if t == "LOCAL_POSITION_NED":
            self.exposed.append((int(m.time_boot_ms), time.monotonic_ns()))


class _StampedSocket:
    """The endpoint's UDP socket, with the monotonic time [ns] at which the newest ``recvfrom`` returned."""

    def __init__(self, sock: Any) -> None:
        self._sock, self.last_ns = sock, 0

    def recvfrom(self, n: int) -> tuple[bytes, Any]:
        got = self._sock.recvfrom(n)
        self.last_ns = time.monotonic_ns()
        return got

    def __getattr__(self, name: str) -> Any:
        return getattr(self._sock, name)


class StampedEndpoint(Endpoint):
    """:class:`Endpoint` plus stamps (see the module docstring); behaviour unchanged."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.sock = _StampedSocket(self.sock)
        self.setpoints: list[tuple[int, int, int]] = []  # (setpoint number, read ns, applied ns)
        self.telemetry: list[tuple[int, int]] = []  # (LOCAL_POSITION_NED time_boot_ms, sent ns)

    def send(self, msg: Any) -> None:
        if msg.get_msgId() == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            self.telemetry.append((int(msg.time_boot_ms), time.monotonic_ns()))
        super().send(msg)

    def _handle(self, now: float, m: Any) -> None:
        if m.get_type() != "SET_POSITION_TARGET_LOCAL_NED":
            super()._handle(now, m)
            return
        before = self.ap.counts["setpoints"]
        super()._handle(now, m)
        if self.ap.counts["setpoints"] > before:  # stored: decoded and applied
            self.setpoints.append((round(m.y / SEQ_SCALE), self.sock.last_ns, time.monotonic_ns()))


def _autopilot(a: argparse.Namespace, stop: Stop) -> dict:
    fleet = Fleet(np.zeros((1, 3)), a.flavour, remotes=[("127.0.0.1", a.remote)], disturbances="none")
    with fleet:
        fleet.endpoints[0].close()
        ep = StampedEndpoint(fleet.autopilots[0], ("127.0.0.1", a.remote))
        fleet.endpoints[0] = ep
        print("READY", flush=True)
        fleet.run(stop)
    return {
        "setpoints": ep.setpoints,
        "telemetry": ep.telemetry,
        "overruns": fleet.overruns,
        "autopilot": fleet.autopilots[0].counts,
        "link": ep.counts,
    }


def _bus(a: argparse.Namespace, stop: Stop) -> dict:
    from bus_schemas import Command, DroneState, Header, SimClock, keys
    from swarmrt.bus import Bus, loopback_config
    from swarmrt.clock import Rate

    with Bus(loopback_config(a.port, [a.connect])) as bus:
        token = bus.declare_token(keys.alive(SWARM, "sim", "sim"))
        if a.clock:
            pub = bus.publisher(keys.clock(SWARM), priority="data_high")
        else:
            pub = bus.publisher(keys.state(SWARM, 0), priority="real_time")
        cmds = bus.subscribe(keys.cmd(SWARM, 0), Command, capacity=64)
        if not pub.wait_matching(20.0):
            return {"error": "no subscriber"}
        print("READY", flush=True)
        rate, k, got, t0 = Rate(1.0 / a.rate), 0, 0, time.monotonic()
        while not stop.requested:
            t = time.monotonic() - t0
            hdr = Header(src="sim", seq=k, stamp=t)
            if a.clock:
                pub.put(SimClock(header=hdr, k=k, t=t))
            else:
                pub.put(DroneState(header=hdr, uav=0, k=k, t=t, pos=(0.0, 0.0, 2.0), vel=(0.0, 0.0, 0.0),
                                   acc=(0.0, 0.0, 0.0)))  # fmt: skip
            k += 1
            rate.sleep()
            got += len(cmds.drain())
        token.undeclare()
    return {"states": k, "commands": got, "overruns": rate.overruns}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m swarmrt.bench.mavlink_peer", description=__doc__.splitlines()[0]
    )
    sub = ap.add_subparsers(dest="role", required=True)
    p = sub.add_parser("autopilot")
    p.add_argument("--remote", type=int, required=True, help="the agent's UDP port on 127.0.0.1")
    p.add_argument("--flavour", choices=("px4", "ardupilot"), default="px4")
    b = sub.add_parser("bus")
    b.add_argument("--port", type=int, required=True, help="own zenoh TCP port on 127.0.0.1")
    b.add_argument("--connect", type=int, required=True, help="the agent's zenoh TCP port")
    b.add_argument("--rate", type=float, required=True, help="DroneState rate [Hz]")
    b.add_argument("--clock", action="store_true", help="publish SimClock instead of DroneState")
    a = ap.parse_args(argv)
    logs.setup("WARNING", role=f"bench-{a.role}")
    stop = Stop()
    out = _autopilot(a, stop) if a.role == "autopilot" else _bus(a, stop)
    stop.disarm()
    print(json.dumps(out), flush=True)
    return 0


if __name__ == "__main__":
    die_with_parent()
    sys.exit(main())
