"""``Simulator``: the sim's compute, without I/O. :mod:`sim.server` puts it on the bus; the in-process
runner calls it directly. Tick k: ``states()`` gives every UAV's :class:`DroneState` at ``t_k``;
``step(commands, lost)`` applies the forces (ZOH) and integrates the true dynamics to ``t_{k+1}``. The states
are what the vehicles' estimators give (``sim.disturbances.sensor``: noise drawn once per tick and a delay of
whole ticks, :mod:`sim.sensing`; off by default, then the truth): the same draws whether published once or
again in a tick, so the processes and the in-process runner see the same states. The position-hold failsafe
flies on them too.

Commands and their age. ``commands`` maps a UAV to the newest command known for it (lockstep: the ones for
tick k; realtime: the newest that arrived, whatever its tick). A command made for tick ``j`` has, at tick k,
the age ``k - j`` ticks (sim time ``(k - j) dt``): same rule in both clock modes, from the command's own ``k``.
A command is *fresh* when its tick is newer than the last one applied for that UAV; one for a tick ahead of
the sim, with a non-finite force or for another UAV is rejected (counted, treated as missing). Every fresh
command is clamped to the vehicle limits (:mod:`sim.limits`: thrust, no negative thrust, tilt; counted).
A UAV with no fresh command keeps its last one (all start at nominal hover), so a late command bridges a
tick or two.

Failsafe. Once a UAV's last command is older than ``sim.failsafe_after_s`` (a UAV never commanded: since
tick 0), or at once when ``lost`` names it (its agent's liveliness token is gone and no fresh command came,
``sim.failsafe_on_agent_loss``), its flight controller enters the position-hold failsafe of
:mod:`sim.failsafe`: a closed-loop PID with integral action holding the position of that moment under the
true dynamics (not an open-loop nominal-mass hover, which lets a 5 % heavier vehicle sink). Only a fresh
command, at most ``failsafe_after_s`` old, releases it. Per UAV it counts entries, releases, time in
failsafe and the worst drift from the hold point (true position, each tick in failsafe); :meth:`report`.

No input can crash or NaN the simulator: every force that reaches :class:`sim.world.World` is finite and
within the vehicle limits. Only transitions are logged (``sim.core``): a UAV's commands starting to be held
and coming back (INFO; DEBUG before its first command), the failsafe engaging (WARNING) and releasing (INFO),
its first clamped and first rejected command (WARNING; later ones are counted); never one line per tick.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Collection

import numpy as np

from bus_schemas import Command, DroneState, Header, SimUavReport
from sim.failsafe import PositionHold
from sim.limits import VehicleLimits, clamp_force
from sim.world import World
from swarmrt.config import RunConfig
from swarmrt.dynamics import PointMassParams

log = logging.getLogger(__name__)


class Simulator:
    def __init__(self, cfg: RunConfig) -> None:
        self.cfg = cfg
        self.scenario = cfg.build_scenario()
        params = PointMassParams(cfg.nmpc.mass, cfg.nmpc.g0)
        self.world = World(
            params,
            cfg.sim.disturbances,
            self.scenario.n_uav,
            cfg.nmpc.dt,
            cfg.sim.substeps,
            cfg.seed,
            self._x0(),
        )
        M = self.n_uav = self.scenario.n_uav
        self.dt = cfg.nmpc.dt
        self.limits = VehicleLimits(cfg.sim.max_thrust_n, cfg.sim.max_tilt_deg)
        self.hover = params.hover_force()
        if not np.array_equal(clamp_force(self.hover, self.limits), self.hover):
            raise ValueError(
                f"sim.max_thrust_n = {cfg.sim.max_thrust_n} N cannot even hover the nominal vehicle "
                f"({self.hover[2]:.3f} N)"
            )
        self.hold = PositionHold(M, params.mass, params.g0, self.dt, self.limits)
        self.u = np.tile(self.hover, (M, 1))  # force applied over the last step (M, 3) [N]
        self._cmd = self.u.copy()  # last usable command, clamped (M, 3) [N]
        self._cmd_k = np.full(M, -1, dtype=np.int64)  # its tick (-1: none yet, the start-up hover)
        self._failsafe_after = int(np.ceil(cfg.sim.failsafe_after_s / self.dt - 1e-9))
        self.rejected_unknown = 0  # refused commands for no valid UAV index (not in any UAV's count)
        self._held = np.zeros(M, dtype=np.int64)
        self._clamped = np.zeros(M, dtype=np.int64)
        self._rejected = np.zeros(M, dtype=np.int64)
        self._fs_entries = np.zeros(M, dtype=np.int64)
        self._fs_releases = np.zeros(M, dtype=np.int64)
        self._fs_ticks = np.zeros(M, dtype=np.int64)
        self._fs_worst = np.zeros(M)
        self._fs_since = np.zeros(M, dtype=np.int64)  # tick the current failsafe began
        self._missing = np.zeros(M, dtype=np.int64)  # consecutive ticks without a fresh command

    def _x0(self) -> np.ndarray:
        """Start states (M, 6): the scenario's, positions jittered by ``sim.x0_jitter`` (seeded)."""
        x0 = np.array(self.scenario.x0(), dtype=float)
        if self.cfg.sim.x0_jitter > 0:
            rng = np.random.default_rng([int(self.cfg.seed), 0x5EED])
            x0[:, :3] += rng.normal(0.0, self.cfg.sim.x0_jitter, (x0.shape[0], 3))
        return x0

    @property
    def k(self) -> int:
        return self.world.k

    @property
    def t(self) -> float:
        return self.world.t

    # swarm totals, from the per-UAV counters
    @property
    def held(self) -> int:
        """UAV-ticks flown on a held command."""
        return int(self._held.sum())

    @property
    def failsafe_ticks(self) -> int:
        """UAV-ticks flown in the position-hold failsafe."""
        return int(self._fs_ticks.sum())

    @property
    def clamped(self) -> int:
        return int(self._clamped.sum())

    @property
    def rejected(self) -> int:
        """Every refused command, those of unknown UAVs (``rejected_unknown``) included."""
        return int(self._rejected.sum()) + self.rejected_unknown

    @property
    def in_failsafe(self) -> np.ndarray:
        """(M,) bool: UAVs in the position-hold failsafe now (a copy)."""
        return self.hold.engaged.copy()

    def command_age(self, i: int) -> int:
        """Age [ticks] at the current tick of UAV ``i``'s newest usable command (k + 1 if it never had one)."""
        return int(self.world.k - self._cmd_k[i])

    def states(self) -> list[DroneState]:
        return drone_states(self.world.measured_state, self.world.measured_acc, self.world.k, self.world.t)

    def reject(self, uav: int | None, why: str) -> None:
        """Count a refused command of ``uav`` (None: no valid UAV index); the first per UAV is logged."""
        if uav is None or not 0 <= uav < self.n_uav:
            self.rejected_unknown += 1
            if self.rejected_unknown == 1:
                log.warning("command rejected (%s); further ones for unknown UAVs are counted", why)
            return
        self._rejected[uav] += 1
        if self._rejected[uav] == 1:
            log.warning(
                "uav%d: command rejected at tick %d (%s); further rejections are counted", uav, self.k, why
            )

    def _usable(self, i: int, c: Command) -> np.ndarray | None:
        """The force (3,) of command ``c`` for UAV ``i``, or None (rejected and counted)."""
        try:
            ck, uav = c.k, c.uav
            f = np.array(c.force, dtype=float)
        except (AttributeError, TypeError, ValueError) as exc:
            self.reject(i, f"malformed: {type(exc).__name__}")
            return None
        if isinstance(ck, bool) or not isinstance(ck, (int, np.integer)) or ck < 0:
            self.reject(i, f"bad tick {ck!r}")
        elif ck > self.world.k:
            self.reject(i, f"made for tick {ck}, ahead of the sim at tick {self.world.k}")
        elif uav != i:
            self.reject(i, f"it is for uav {uav!r}")
        elif f.shape != (3,) or not np.all(np.isfinite(f)):
            self.reject(i, f"force {c.force!r} is not 3 finite numbers")
        else:
            return f
        return None

    def step(self, commands: dict[int, Command], lost: Collection[int] = ()) -> None:
        """Apply ``commands`` (UAV -> its newest command) and integrate one tick; ``lost``: UAVs whose agent
        is known gone (failsafe at once unless a fresh command came). See the module docstring."""
        k, thr = self.world.k, self._failsafe_after
        x = self.world.measured_state
        on_loss = self.cfg.sim.failsafe_on_agent_loss
        new = np.zeros(self.n_uav, dtype=bool)
        raw = np.zeros((self.n_uav, 3))
        for i in range(self.n_uav):
            c = commands.get(i)
            if c is not None and (f := self._usable(i, c)) is not None and c.k > self._cmd_k[i]:
                self._cmd_k[i], raw[i], new[i] = c.k, f, True
        if new.any():
            self._clamp(new, raw)
        for i in range(self.n_uav):
            fresh = bool(new[i])
            age = k - int(self._cmd_k[i])
            fresh = fresh and age <= thr  # a new command already older than the failsafe limit is no use
            missed = int(self._missing[i])
            self._missing[i] = 0 if fresh else missed + 1
            if self.hold.engaged[i] and fresh:
                self._release(i, missed)
            elif self.hold.engaged[i] or (not fresh and (age > thr or (on_loss and i in lost))):
                if not self.hold.engaged[i]:
                    self._engage(i, age, x[i, :3], gone=age <= thr)
                self.u[i] = self.hold.force(i, x[i, :3], x[i, 3:6])
                self._fs_ticks[i] += 1
                continue
            elif fresh and missed:
                self._log_back(i, missed)
            elif not fresh:
                if missed == 0:
                    self._log_hold(i)
                self._held[i] += 1
            self.u[i] = self._cmd[i]
        self.world.step(self.u)
        eng = self.hold.engaged
        if eng.any():
            drift = np.linalg.norm(self.world.state[eng, :3] - self.hold.target[eng], axis=1)
            self._fs_worst[eng] = np.maximum(self._fs_worst[eng], drift)

    def _clamp(self, new: np.ndarray, raw: np.ndarray) -> None:
        """The new commands ``raw[new]`` (N, 3) clamped into ``self._cmd[new]``, clamps counted (one call for
        the swarm: ~20 us, not per UAV)."""
        u = clamp_force(raw[new], self.limits)
        self._cmd[new] = u
        for i, f, a in zip(np.flatnonzero(new), raw[new], u, strict=True):
            if np.array_equal(a, f):
                continue
            self._clamped[i] += 1
            if self._clamped[i] == 1:
                log.warning(
                    "uav%d: command for tick %d clamped to the vehicle limits (max thrust %g N, max tilt %g deg):"
                    " %s -> %s N; further clamps are counted",
                    i,
                    self._cmd_k[i],
                    self.limits.max_thrust_n,
                    self.limits.max_tilt_deg,
                    _fmt(f),
                    _fmt(a),
                )

    def report(self) -> list[SimUavReport]:
        """Every UAV's counters so far (a failsafe still engaged counts up to now)."""
        return [
            SimUavReport(
                uav=i,
                failsafe_entries=int(self._fs_entries[i]),
                failsafe_releases=int(self._fs_releases[i]),
                failsafe_time_s=float(self._fs_ticks[i] * self.dt),
                failsafe_worst_drift_m=float(self._fs_worst[i]),
                held=int(self._held[i]),
                clamped=int(self._clamped[i]),
                rejected=int(self._rejected[i]),
            )
            for i in range(self.n_uav)
        ]

    # transitions only (called from step on the tick where the state of UAV i changes)
    def _engage(self, i: int, age: int, pos: np.ndarray, gone: bool) -> None:
        self.hold.engage(i, pos)
        self._fs_entries[i] += 1
        self._fs_since[i] = self.world.k
        where = _fmt(pos)
        if gone:
            log.warning(
                "uav%d: agent gone (liveliness), last command for tick %d: position-hold failsafe engaged"
                " at tick %d, holding %s m",
                i,
                int(self._cmd_k[i]),
                self.world.k,
                where,
            )
        else:
            log.warning(
                "uav%d: no command for %d ticks (%.2f s): position-hold failsafe engaged at tick %d, holding %s m",
                i,
                age,
                age * self.dt,
                self.world.k,
                where,
            )

    def _release(self, i: int, missing: int) -> None:
        self.hold.release(i)
        self._fs_releases[i] += 1
        log.info(
            "uav%d: commands back at tick %d after %d missing ticks: failsafe released (%.2f s in failsafe,"
            " worst drift so far %.3f m)",
            i,
            self.world.k,
            missing,
            (self.world.k - self._fs_since[i]) * self.dt,
            self._fs_worst[i],
        )

    def _log_hold(self, i: int) -> None:
        k = self.world.k  # k == 0: no command yet at start-up, it hovers
        level = logging.DEBUG if k == 0 else logging.INFO
        log.log(level, "uav%d: no command for tick %d, holding its last", i, k)

    def _log_back(self, i: int, n: int) -> None:
        k = self.world.k
        first = k == n  # the hold began at tick 0: this is the UAV's first command
        log.log(
            logging.DEBUG if first else logging.INFO,
            "uav%d: %s at tick %d after %d held ticks",
            i,
            "first command" if first else "commands back",
            k,
            n,
        )


def _fmt(v: np.ndarray) -> str:
    return (
        "(" + ", ".join(f"{x:.3g}" if math.isfinite(x) else str(x) for x in np.asarray(v, dtype=float)) + ")"
    )


def drone_states(x: np.ndarray, acc: np.ndarray, k: int, t: float) -> list[DroneState]:
    """The sim's ``DroneState`` of every UAV at tick ``k``, time ``t`` [s]: ``x`` (M, 6) pos + vel and
    ``acc`` (M, 3), world ENU [m, m/s, m/s^2]."""
    return [
        DroneState(
            header=Header(src="sim", seq=k, stamp=t),
            uav=i,
            k=k,
            t=t,
            pos=tuple(map(float, x[i, :3])),
            vel=tuple(map(float, x[i, 3:6])),
            acc=tuple(map(float, acc[i])),
        )
        for i in range(x.shape[0])
    ]
