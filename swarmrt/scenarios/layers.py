"""Layers that move against each other: the downwash scenarios ``downwash-cross`` and ``stack-tight``.

:class:`ShuttleReference` is a :class:`FormationReference` whose offsets also shuttle: UAV i's slot is
``o_i + a_i sin(omega t + phi_i)`` with amplitude ``a_i`` (3,) [m] (zero: a fixed slot), so UAVs with different
``a_i`` pass each other repeatedly, at the relative speed ``|a_i - a_j| omega`` when their slots coincide
horizontally. Pairs that move against each other have no formation term (``d_ref() = 0``: separation only);
pairs that shuttle together keep their base distance.

* ``downwash-cross``: two layers ``dz`` apart (default 0.5 m), two UAVs side by side in each (``d_ref`` apart
  in y); the lower layer shuttles in x with amplitude ``amplitude`` at peak relative speed ``speed`` (default
  1.5 m, 3 m/s: a pass under the upper UAV every pi amplitude / speed = 1.57 s, the first at 0.79 s: the
  lower layer starts at the far end); centre hovering at
  ``altitude``. Fly it with ``nmpc.d_min`` below ``dz - nmpc.sep_margin`` (0.3 m in
  ``deploy/configs/residual-regime2.yaml``), or the separation constraint holds the layers apart at crossings.
* ``stack-tight``: a column of ``n_uav`` UAVs ``dz`` apart (default 3, 0.6 m: 0.05 m above the default
  ``nmpc.d_min + sep_margin``), every second level from the top down shuttling in x (amplitude ``amplitude``,
  peak speed ``speed``: it leaves and re-enters the column, so the wake on the UAVs below switches on and off);
  the centre flies a circle of ``radius`` at ``centre_speed``. The separation-violation scenario.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from swarmrt.scenarios.paths import Circle, Hover, _t
from swarmrt.scenarios.reference import FormationReference


@dataclass(frozen=True, eq=False)
class ShuttleReference(FormationReference):
    """``shuttle`` (M, 3) amplitudes [m], ``omega`` [rad/s], ``phase`` (M,) [rad]; see the module docstring."""

    shuttle: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    omega: float = 1.0
    phase: np.ndarray | None = None

    def __post_init__(self) -> None:
        super().__post_init__()
        a = np.array(self.shuttle, dtype=float)
        phase = np.zeros(self.n_uav) if self.phase is None else np.array(self.phase, dtype=float)
        if a.shape != (self.n_uav, 3) or phase.shape != (self.n_uav,):
            raise ValueError(f"ShuttleReference needs shuttle ({self.n_uav}, 3) and phase ({self.n_uav},)")
        if not (np.isfinite(self.omega) and self.omega > 0):
            raise ValueError(f"ShuttleReference.omega must be > 0, got {self.omega}")
        object.__setattr__(self, "shuttle", a)
        object.__setattr__(self, "phase", phase)

    def _moves(self, t: np.ndarray, cols: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The shuttle displacement and its two derivatives, each (K, M', 3)."""
        a = self.shuttle if cols is None else self.shuttle[cols]
        ph = self.phase if cols is None else self.phase[cols]
        th = self.omega * _t(t)[:, None] + ph[None]  # (K, M')
        s, c = np.sin(th)[..., None], np.cos(th)[..., None]
        return a * s, self.omega * a * c, -(self.omega**2) * a * s

    def slot_offsets(
        self, t: np.ndarray, cols: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        o, do, ddo = super().slot_offsets(t, cols)
        m, dm, ddm = self._moves(t, cols)
        return o + m, do + dm, ddo + ddm

    def _ref_one(self, i: int, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, v, a = super()._ref_one(i, t)
        m, dm, ddm = self._moves(t, np.array([i]))
        return p + m[:, 0], v + dm[:, 0], a + ddm[:, 0]

    def d_ref(self, t: float | None = None) -> np.ndarray:
        """Pairwise distances (M, M) [m] at ``t``; None: the base distances of the pairs that shuttle together
        (0, separation only, for the pairs that move against each other)."""
        d = super().d_ref(t)
        if t is None:
            together = np.all(self.shuttle[:, None] == self.shuttle[None, :], axis=-1)
            d = np.where(together, d, 0.0)
        return d


def downwash_cross(dz: float = 0.5, d_ref: float = 1.2, amplitude: float = 1.5, speed: float = 3.0,
                   altitude: float = 2.0, duration: float = 20.0):  # fmt: skip
    """Two layers of two UAVs, ``dz`` [m] apart, the lower shuttling under the upper; module docstring."""
    from swarmrt.scenarios import Scenario

    if not (dz > 0 and d_ref > 0 and amplitude > 0 and speed > 0):
        raise ValueError("downwash-cross needs dz, d_ref, amplitude and speed > 0")
    y = 0.5 * d_ref
    off = np.array([[0.0, -y, dz / 2], [0.0, y, dz / 2], [0.0, -y, -dz / 2], [0.0, y, -dz / 2]])
    shuttle = np.zeros((4, 3))
    shuttle[2:, 0] = amplitude
    phase = np.where(shuttle[:, 0] > 0, 0.5 * np.pi, 0.0)  # start at the far end, at rest relative
    ref = ShuttleReference(
        Hover((0.0, 0.0, altitude)), off, shuttle=shuttle, omega=speed / amplitude, phase=phase
    )
    return Scenario("downwash-cross", ref, duration, d_ref)


def stack_tight(n_uav: int = 3, dz: float = 0.6, amplitude: float = 0.8, speed: float = 2.0,
                radius: float = 6.0, centre_speed: float = 1.0, altitude: float = 2.5,
                duration: float = 20.0):  # fmt: skip
    """A column of ``n_uav`` UAVs ``dz`` [m] apart, every second level shuttling; module docstring."""
    from swarmrt.scenarios import Scenario

    n = int(n_uav)
    if n < 2 or not (dz > 0 and amplitude > 0 and speed > 0 and radius > 0 and centre_speed > 0):
        raise ValueError("stack-tight needs n_uav >= 2 and dz, amplitude, speed, radius, centre_speed > 0")
    z = dz * (np.arange(n)[::-1] - (n - 1) / 2.0)  # UAV 0 on top
    off = np.stack([np.zeros(n), np.zeros(n), z], axis=1)
    shuttle = np.zeros((n, 3))
    shuttle[1::2, 0] = amplitude
    centre = Circle(radius, centre_speed, altitude)
    phase = np.where(shuttle[:, 0] > 0, 0.5 * np.pi, 0.0)  # start out of the column, at rest relative
    ref = ShuttleReference(centre, off, shuttle=shuttle, omega=speed / amplitude, phase=phase)
    return Scenario("stack-tight", ref, duration, dz)
