"""The simulator as a :class:`~agents.vehicle.Vehicle`: ``DroneState`` in, ``Command`` out, over the bus.

:func:`vehicle_state` and :func:`command_for` are the whole translation; the in-process runner
(:mod:`swarmrt.run.inprocess`) calls the same two functions, so the agent sees the same inputs and the sim the
same commands with or without the bus (the runners stay bit-equal). The simulated vehicle is always armed and
follows the agent's force in every mode (the agent's own mode logic holds or lands it), so mode and arm
requests are accepted at once.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from agents.vehicle import Setpoint, VehicleMode, VehicleState, VehicleStats
from bus_schemas import Command, DroneState, Header, keys
from swarmrt.bus import Bus


def vehicle_state(s: DroneState) -> VehicleState:
    """A decoded ``DroneState`` (validated: finite, ENU) as the agent's :class:`VehicleState`."""
    return VehicleState(s.k, s.t, np.array(s.pos), np.array(s.vel), np.array(s.acc), "ok")


@dataclass(frozen=True)
class HoldSafe:
    """The force guard of :func:`hold_safe_force`: ``v_max`` [m/s] (``vehicle.max_speed_mps``, the MAVLink
    setpoint cap's quantity), ``t_hold`` [s] (``sim.failsafe_after_s``: how long the flight controller flies a
    last command before its failsafe), ``mass`` [kg] and ``g0`` [m/s^2] (the NMPC's nominal model)."""

    v_max: float
    t_hold: float
    mass: float
    g0: float

    @classmethod
    def of(cls, cfg) -> HoldSafe:
        """From a :class:`~swarmrt.config.RunConfig`."""
        return cls(cfg.vehicle.max_speed_mps, cfg.sim.failsafe_after_s, cfg.nmpc.mass, cfg.nmpc.g0)


def hold_safe_force(force: np.ndarray, vel: np.ndarray, g: HoldSafe) -> np.ndarray:
    """``force`` (3,) [N] (world ENU, hover ``(0, 0, m g)``) such that the vehicle at velocity ``vel`` (3,) [m/s],
    flying it for ``g.t_hold`` (the flight controller holds a last command that long when the next ones are
    lost), stays at or below ``g.v_max`` (nominal model, drag left out): the acceleration's component along
    ``vel`` is cut to the most that allows, the rest kept; ``force`` itself (the same object) where it is safe.

    Measured without it, over one agent's 40 % lossy link (``swarmrt eval faults --only netdrop-40``, 1 run in
    5): the lossy UAV, catching up at full tilt, lost its commands; the sim flew its last one for 0.55 s, from 5 to
    10.8 m/s, and its failsafe, braking from there, passed a neighbour 0.07 m apart."""
    T, m = g.t_hold, g.mass
    a = (np.asarray(force, float) - np.array([0.0, 0.0, m * g.g0])) / m
    v = np.asarray(vel, float)
    if float(np.linalg.norm(v + a * T)) <= g.v_max:
        return force
    speed = float(np.linalg.norm(v))
    if speed < 1e-9:
        return force  # |a| T > v_max from standstill: beyond any force the vehicle limits allow at defaults
    u = v / speed
    a_par = float(a @ u)
    a_perp = a - a_par * u
    lateral = float(np.linalg.norm(a_perp)) * T
    a_par_max = (np.sqrt(max(g.v_max**2 - lateral**2, 0.0)) - speed) / T
    if a_par <= a_par_max:
        return force
    return m * (a_perp + a_par_max * u) + np.array([0.0, 0.0, m * g.g0])


def command_for(sp: Setpoint, uav: int, src: str, vel: np.ndarray | None = None, guard: HoldSafe | None = None
                ) -> Command:  # fmt: skip
    """The simulator's ``Command`` for setpoint ``sp`` (the force; the sim has no use for the rest), the force
    through :func:`hold_safe_force` given the vehicle's velocity ``vel`` (3,) and a ``guard``.

    Built without re-validation: the agent checked the force is finite, and the sim validates at decode.
    """
    f = sp.force if guard is None or vel is None else hold_safe_force(sp.force, vel, guard)
    return Command.model_construct(
        header=Header.model_construct(src=src, seq=sp.k, stamp=sp.t),
        uav=uav,
        k=sp.k,
        t=sp.t,
        force=(float(f[0]), float(f[1]), float(f[2])),
        status=sp.status[:32] or "?",
        solve_ms=max(float(sp.solve_ms), 0.0),
    )


STATE_RING = 8
"""States kept for the agent; it reads only the newest, so more would only be skipped (and counted) later."""


class SimBusVehicle:
    """UAV ``uav`` of the simulator of swarm ``swarm`` on ``bus``."""

    holds_force = True  # the sim flies a lost command's predecessor (sim.core), see agents.vehicle.Vehicle

    def __init__(self, bus: Bus, swarm: str, uav: int, guard: HoldSafe | None = None) -> None:
        self.uav, self.src = uav, f"uav{uav}"
        self.stats = VehicleStats()
        self.guard, self._vel = guard, None  # the newest state's velocity, for the guard
        self.stats.extra["speed_limited"] = 0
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
        st = vehicle_state(got[-1][1])
        self._vel = st.vel
        return st

    def link_up(self) -> bool | None:
        """The sim's liveliness token: None until first seen, then whether it is there (a killed sim's token
        vanishes within milliseconds, when its TCP links close)."""
        up = self._sim_key in self._sim_live.alive()
        self._sim_seen |= up
        return up if self._sim_seen else None

    def send(self, setpoint: Setpoint) -> None:
        cmd = command_for(setpoint, self.uav, self.src, self._vel, self.guard)
        self.stats.extra["speed_limited"] += cmd.force != tuple(float(x) for x in setpoint.force)
        self._pub.put(cmd)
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
