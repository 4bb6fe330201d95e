"""N simulated UAVs, each a MAVLink endpoint, on the sim's true dynamics, in real time on their own clock.

One process, one thread: every tick of ``dt`` (wall clock, :class:`swarmrt.clock.Rate`) the fleet drains all
endpoints' sockets, asks each autopilot for its force, adds the ground's contact force, integrates the true
dynamics one tick (:class:`sim.world.World`: the same point-mass model and disturbances as :mod:`sim.core`),
then sends the telemetry that is due. Independent of the zenoh sim loop.

Ground: a flat ground at each UAV's home altitude (world ENU z of its start position). A UAV on it, or
reaching it within the coming tick, gets the contact force that stops it in that tick:
``N = m_true (-v / dt) - (u + F + m_true g)`` (F the disturbance force at the tick's start), unless the net
force lifts it. It stops within ``|v_z| dt / 2`` of the ground (5 mm landing at 1 m/s at dt = 10 ms).
While resting, wind and drag cannot push it (ground friction holds it).
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from sim.limits import VehicleLimits
from sim.mavlink.autopilot import SimAutopilot
from sim.mavlink.endpoint import Endpoint
from sim.mavlink.flavours import flavour as get_flavour
from sim.mavlink.telemetry import DEFAULT_ORIGIN
from sim.world import World
from swarmrt.clock import Rate
from swarmrt.config.disturbances import DisturbanceConfig
from swarmrt.dynamics import PointMassParams

log = logging.getLogger(__name__)

REMOTE_BASE = 14540  # PX4 SITL's offboard ports: UAV i sends to 127.0.0.1:(14540 + i)
CONTACT_EPS = 1e-3  # [m]


class Fleet:
    """UAVs at ``homes`` (M, 3) world ENU [m], on the ground, disarmed, of MAVLink flavour ``flavour``.

    ``remotes[i]``: where UAV i sends (default ``127.0.0.1:14540 + i``); ``bind_ports[i]``: its local port on
    ``bind_host`` (default loopback)
    (default 0, any free one). ``sysids[i]`` default ``i + 1``. ``dt`` the tick [s], ``substeps`` the
    integration substeps, ``disturbances`` a :class:`DisturbanceConfig` or preset name, ``limits`` the
    vehicle limits, ``origin`` the geodetic origin of world ENU.
    """

    def __init__(
        self,
        homes: np.ndarray,
        flavour: str = "px4",
        *,
        remotes: list[tuple[str, int]] | None = None,
        bind_ports: list[int] | None = None,
        sysids: list[int] | None = None,
        mass: float = 1.0,
        g0: float = 9.81,
        dt: float = 0.01,
        substeps: int = 2,
        disturbances: DisturbanceConfig | str | None = "none",
        limits: VehicleLimits | None = None,
        seed: int = 0,
        origin: tuple[float, float, float] = DEFAULT_ORIGIN,
        signing_keys: list[bytes | None] | None = None,
        bind_host: str = "127.0.0.1",
    ) -> None:
        homes = np.asarray(homes, dtype=float)
        n = homes.shape[0]
        self.n, self.dt = n, float(dt)
        self.ground = homes[:, 2].copy()
        x0 = np.concatenate([homes, np.zeros((n, 3))], axis=1)
        self.world = World(PointMassParams(mass, g0), disturbances, n, dt, substeps, seed, x0)
        limits = limits or VehicleLimits()
        remotes = remotes or [("127.0.0.1", REMOTE_BASE + i) for i in range(n)]
        bind_ports = bind_ports or [0] * n
        sysids = sysids or [i + 1 for i in range(n)]
        self.autopilots = [
            SimAutopilot(get_flavour(flavour), i, sysids[i], homes[i], mass, g0, dt, limits) for i in range(n)
        ]
        self.endpoints: list[Endpoint] = []
        try:
            for i, ap in enumerate(self.autopilots):
                key = signing_keys[i] if signing_keys else None
                self.endpoints.append(Endpoint(ap, remotes[i], bind_ports[i], origin, key, bind_host))
        except OSError:
            self.close()
            raise
        self.contact = np.ones(n, dtype=bool)
        self._t0 = time.monotonic()
        self.overruns = 0
        self.lock = threading.Lock()  # held while a tick runs: snapshot() reads a consistent state
        self._thread: threading.Thread | None = None
        self._stop_flag = threading.Event()
        log.info(
            "%d %s MAVLink endpoints: %s",
            n,
            flavour,
            ", ".join(
                f"uav{i} 127.0.0.1:{e.port} -> {e.remote[0]}:{e.remote[1]}"
                for i, e in enumerate(self.endpoints)
            ),
        )

    def now(self) -> float:
        """The fleet's clock [s] since start (monotonic)."""
        return time.monotonic() - self._t0

    def step(self) -> None:
        """One tick: inputs, forces, contact, integration, telemetry (see the module docstring)."""
        now = self.now()
        for e in self.endpoints:
            e.poll(now)
        with self.lock:
            self._integrate(now)
        for e in self.endpoints:
            e.stream(now)

    def _integrate(self, now: float) -> None:
        x = self.world.state
        u = np.array(
            [ap.tick(now, x[i, :3], x[i, 3:], bool(self.contact[i])) for i, ap in enumerate(self.autopilots)]
        )
        self.world.step(u + self._contact_force(x, u))
        x = self.world.state
        self.contact = x[:, 2] <= self.ground + CONTACT_EPS
        for i, ap in enumerate(self.autopilots):
            ap.pos, ap.vel = x[i, :3].copy(), x[i, 3:].copy()

    def snapshot(self) -> tuple[np.ndarray, np.ndarray]:
        """True state (M, 6) [m, m/s] and mean acceleration over the last tick (M, 3) [m/s^2], world ENU."""
        with self.lock:
            return self.world.state, self.world.acc

    def _contact_force(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        w, dt = self.world, self.dt
        reach = x[:, 2] + np.minimum(x[:, 5], 0.0) * dt <= self.ground + CONTACT_EPS
        if not reach.any():
            return np.zeros_like(u)
        m = w.true_mass[:, None]
        f = w.disturbances.force(w.t, x[:, :3], x[:, 3:], u) if w.disturbances.active else 0.0
        net = u + f + m * w.params.gravity
        normal = m * (-x[:, 3:] / dt) - net
        on = reach & (normal[:, 2] > 0)
        return np.where(on[:, None], normal, 0.0)

    def run(self, stop=None, duration_s: float | None = None) -> None:
        """Tick in real time until ``stop.requested`` (a :class:`swarmrt.procargs.Stop`) or ``duration_s``."""
        rate = Rate(self.dt)
        end = None if duration_s is None else self.now() + duration_s
        while not (stop is not None and stop.requested) and (end is None or self.now() < end):
            self.step()
            rate.sleep()
        self.overruns = rate.overruns

    def start(self) -> Fleet:
        """Tick in a background thread until :meth:`close`."""
        self._thread = threading.Thread(target=self._background, name="mavlink-fleet", daemon=True)
        self._thread.start()
        return self

    def _background(self) -> None:
        self.run(_EventStop(self._stop_flag))

    def close(self) -> None:
        self._stop_flag.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(5.0)
        for e in self.endpoints:
            e.close()

    def __enter__(self) -> Fleet:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _EventStop:
    """The ``stop.requested`` protocol of :meth:`Fleet.run` over a :class:`threading.Event`."""

    def __init__(self, ev: threading.Event) -> None:
        self._ev = ev

    @property
    def requested(self) -> bool:
        return self._ev.is_set()
