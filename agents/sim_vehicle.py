"""The simulator as a :class:`~agents.vehicle.Vehicle`: ``DroneState`` in, ``Command`` out, over the bus.

:func:`vehicle_state` and :func:`command_for` are the whole translation; the in-process runner
(:mod:`swarmrt.run.inprocess`) calls the same two functions, so the agent sees the same inputs and the sim the
same commands with or without the bus (the runners stay bit-equal). The simulated vehicle is always armed and
follows the agent's force in every mode (the agent's own mode logic holds or lands it), so mode and arm
requests are accepted at once.
"""

from __future__ import annotations

import numpy as np

from agents.vehicle import Setpoint, VehicleMode, VehicleState, VehicleStats
from bus_schemas import Command, DroneState, Header, keys
from swarmrt.bus import Bus


def vehicle_state(s: DroneState) -> VehicleState:
    """A decoded ``DroneState`` (validated: finite, ENU) as the agent's :class:`VehicleState`."""
    return VehicleState(s.k, s.t, np.array(s.pos), np.array(s.vel), np.array(s.acc), "ok")


def command_for(sp: Setpoint, uav: int, src: str) -> Command:
    """The simulator's ``Command`` for setpoint ``sp`` (the force; the sim has no use for the rest).

    Built without re-validation: the agent checked the force is finite, and the sim validates at decode.
    """
    return Command.model_construct(
        header=Header.model_construct(src=src, seq=sp.k, stamp=sp.t),
        uav=uav,
        k=sp.k,
        t=sp.t,
        force=(float(sp.force[0]), float(sp.force[1]), float(sp.force[2])),
        status=sp.status[:32] or "?",
        solve_ms=max(float(sp.solve_ms), 0.0),
    )


STATE_RING = 8
"""States kept for the agent; it reads only the newest, so more would only be skipped (and counted) later."""


class SimBusVehicle:
    """UAV ``uav`` of the simulator of swarm ``swarm`` on ``bus``."""

    def __init__(self, bus: Bus, swarm: str, uav: int) -> None:
        self.uav, self.src = uav, f"uav{uav}"
        self.stats = VehicleStats()
        self.sub = bus.subscribe(keys.state(swarm, uav), DroneState, capacity=STATE_RING)
        self._pub = bus.publisher(keys.cmd(swarm, uav), priority="real_time")  # drops, never blocks
        self._sim_key = keys.alive(swarm, "sim", "sim")
        self._sim_live = bus.liveliness(self._sim_key, capacity=16)
        self._sim_seen = False
        self._closed = False

    def state(self, timeout_s: float = 0.0) -> VehicleState | None:
        got = self.sub.drain()
        if not got and timeout_s > 0:
            one = self.sub.recv(timeout=timeout_s)
            got = [] if one is None else [one, *self.sub.drain()]
        self.stats.decode_errors = self.sub.decode_errors
        self.stats.extra["overwritten"] = self.sub.overwritten
        if not got:
            return None
        self.stats.states += 1
        self.stats.skipped += len(got) - 1
        return vehicle_state(got[-1][1])

    def link_up(self) -> bool | None:
        """The sim's liveliness token: None until first seen, then whether it is there (a killed sim's token
        vanishes within milliseconds, when its TCP links close)."""
        up = self._sim_key in self._sim_live.alive()
        self._sim_seen |= up
        return up if self._sim_seen else None

    def send(self, setpoint: Setpoint) -> None:
        self._pub.put(command_for(setpoint, self.uav, self.src))
        self.stats.setpoints += 1

    def request_mode(self, mode: VehicleMode) -> bool:
        return True

    def arm(self, armed: bool) -> bool:
        return True

    def finish(self) -> None:
        """Nothing of its own to stop (:meth:`agents.vehicle.Vehicle.finish`)."""

    def close(self) -> None:
        if not self._closed:
            self._closed = True
            self.sub.close()
            self._sim_live.close()
