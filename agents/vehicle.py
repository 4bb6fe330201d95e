"""The ``Vehicle`` contract: how an agent drives the aircraft it flies, whatever is behind it.

The agent (:class:`agents.drone.DroneAgent`) never talks to a simulator or an autopilot directly. Its process
loop (:mod:`agents.process`) asks a :class:`Vehicle` for the newest state, hands the tick's
:class:`VehicleState` to the agent, and sends back the tick's :class:`Setpoint`. Implementations:

* :class:`agents.sim_vehicle.SimBusVehicle` -- the simulator over the bus (``DroneState`` in, ``Command`` out);
* a MAVLink vehicle (PX4 offboard / ArduPilot GUIDED) comes next and needs nothing more than this contract:
  its telemetry is NED (:func:`swarmrt.frames.ned_to_enu` on the way in, ``enu_to_ned`` on the way out) and
  a flight controller accepts position + velocity + acceleration setpoints, which :class:`Setpoint` carries
  (the plan's next stage, and the commanded acceleration).

Frames and units everywhere: world ENU (x east, y north, z up), metres, seconds, m/s, m/s^2, newtons; times on
the swarm clock (sim time in lockstep, wall time in realtime).

*Newest, never old.* ``state()`` returns the newest state received since the last call and drops older ones
(counted in ``VehicleStats.skipped``): an agent that falls behind must control from where the vehicle is now,
never work through a backlog of where it was (oldest-first reads once flew a UAV to z = 290 m).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Protocol, runtime_checkable

import numpy as np

Health = Literal["ok", "degraded", "lost"]
"""``ok``: fresh telemetry, vehicle healthy; ``degraded``: flying but something is off (e.g. no position
estimate quality, low battery); ``lost``: no telemetry for longer than the vehicle's timeout."""

VehicleMode = Literal["offboard", "hold", "land"]
"""Modes the agent can request of its vehicle: ``offboard`` (follow the agent's setpoints; GUIDED on
ArduPilot), ``hold`` (the autopilot holds position by itself), ``land``."""


@dataclass(frozen=True)
class VehicleState:
    """The vehicle at one instant: ``k`` control tick (lockstep; -1 if the vehicle has no tick), ``t`` [s],
    ``pos`` (3,) [m], ``vel`` (3,) [m/s], ``acc`` (3,) [m/s^2] (zeros if unknown), world ENU; ``health``."""

    k: int
    t: float
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    health: Health = "ok"

    @property
    def x(self) -> np.ndarray:
        """State (6,) = (pos, vel), the NMPC's x0."""
        return np.concatenate([self.pos, self.vel])


@dataclass(frozen=True)
class Setpoint:
    """What the agent commands for the period that starts at ``t`` (tick ``k``, the state it answers).

    ``force`` (3,) [N] collective thrust vector, gravity NOT included (hover is ``(0, 0, m g)``): what the
    simulator applies. ``acc`` (3,) [m/s^2] the acceleration that force gives under the agent's model,
    ``(force - Delta-hat_0) / m_bar + g``; ``pos`` (3,) [m] and ``vel`` (3,) [m/s] the plan's next stage
    (``t + dt``): with ``acc`` the position + velocity + acceleration triple a flight controller accepts.
    ``plan`` (N+1, 6) the whole predicted trajectory on ``t + k dt`` (NaN rows when the controller had none);
    ``status`` the controller's status, ``solve_ms`` its solve time.
    """

    k: int
    t: float
    force: np.ndarray
    acc: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    plan: np.ndarray
    status: str
    solve_ms: float


@dataclass
class VehicleStats:
    """Counters every vehicle keeps: states read, states skipped (older than the newest), setpoints sent,
    malformed inputs dropped."""

    states: int = 0
    skipped: int = 0
    setpoints: int = 0
    decode_errors: int = 0
    extra: dict[str, int] = field(default_factory=dict)


@runtime_checkable
class Vehicle(Protocol):
    """The agent's side of one aircraft. Every method returns promptly (``state`` waits at most ``timeout_s``).

    ``holds_force``: the flight controller flies the last *force* it got while the next ones are lost (the
    simulator, thrust-vector control), so a command on an unsteady link can accelerate the vehicle for
    ``sim.failsafe_after_s``; the agent leaves such a vehicle to its failsafe until the link is steady
    (:mod:`agents.process`). False for position/velocity setpoints (MAVLink), which the agent holds itself."""

    stats: VehicleStats
    holds_force: bool

    def state(self, timeout_s: float = 0.0) -> VehicleState | None:
        """The newest state received since the last call, waiting up to ``timeout_s`` [s]; None if none came.
        Older states still queued are dropped (``stats.skipped``)."""
        ...

    def send(self, setpoint: Setpoint) -> None:
        """Command ``setpoint`` (never raises on a transport hiccup; counts instead)."""
        ...

    def request_mode(self, mode: VehicleMode) -> bool:
        """Ask the vehicle for ``mode``; True once it is accepted (a simulator accepts at once)."""
        ...

    def arm(self, armed: bool) -> bool:
        """Arm (True) or disarm (False); True once the vehicle reports it."""
        ...

    def link_up(self) -> bool | None:
        """Whether the link to the vehicle is known to be up: False as soon as its heartbeat or liveliness is
        gone (the agent stops commanding at once), None while the vehicle gives no such signal (the agent then
        relies on ``agent.vehicle_lost_after_s`` without a state alone)."""
        ...

    def finish(self) -> None:
        """The agent's run is over: the vehicle sends nothing of its own from now on (a MAVLink vehicle's stall
        hold, :mod:`agents.mavlink_run`); a simulated vehicle has nothing to stop. Idempotent."""
        ...

    def close(self) -> None:
        """Release the vehicle's resources (subscriptions, links); idempotent."""
        ...
