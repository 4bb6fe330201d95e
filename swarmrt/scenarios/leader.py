"""Leaders to follow (``agent.reference: predicted``): a replay of a real recorded flight as a centre path.

:class:`Replay` plays one drone's recorded track (read with :mod:`swarmrt.dataset.importers` from
``../shared/data/real``, never copied into the repository; ``SWARMRT_REAL_DATA`` overrides the folder) as a
centre trajectory: the track resampled to 10 Hz, spatially scaled by ``scale`` about its first sample, rotated
about z by ``yaw_deg``, shifted so that its first sample lies at (0, 0) horizontally and its lowest point at
``altitude``; played ``speed`` times as fast. Between the samples it is the C^1 cubic Hermite curve with
central-difference slopes (position, velocity and acceleration mutually consistent); before the start and
after the end it holds the end sample still.

:data:`REPLAYS` names the recordings (``replay:<name>`` in ``swarmrt eval follow``) with their scale and
speed: ``uzh-fpv-5`` (UZH-FPV ``indoor_forward_5``, racing drone, 19 s, median 3.0 m/s, kept as flown) and
``crazyflie-spiral`` (crazyflie_mocap ``20240816_00_22_16``, a 31.5 s spiral climb from the floor to 1.5 m at
up to 1.1 m/s, scaled 3x in space at its own pace: the 3 m formation's scale, up to 3.5 m/s, 4.5 m of climb).
``triangle-replay`` (scenario, :func:`replay_triangle`): the triangle of side ``d_ref`` on a replay,
``recording`` the index in :data:`REPLAYS`.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

from swarmrt.scenarios.layouts import triangle_offsets
from swarmrt.scenarios.paths import PVA, _t
from swarmrt.scenarios.reference import FormationReference


@dataclass(frozen=True)
class ReplaySpec:
    path: str  # relative to the real-data folder
    scale: float  # spatial scale about the first sample
    speed: float  # playback speed (1 = as recorded)


REPLAYS: dict[str, ReplaySpec] = {
    "uzh-fpv-5": ReplaySpec("uzh_fpv_10hz/indoor_forward_5_davis_with_gt.txt", 1.0, 1.0),
    "crazyflie-spiral": ReplaySpec("crazyflie_mocap/20240816_00_22_16.csv", 3.0, 1.0),
}
REPLAY_NAMES = tuple(REPLAYS)


def real_data_dir() -> Path:
    """The real recordings: ``$SWARMRT_REAL_DATA`` or ``../shared/data/real`` beside the repository."""
    env = os.environ.get("SWARMRT_REAL_DATA")
    return Path(env) if env else Path(__file__).resolve().parents[3] / "shared" / "data" / "real"


@lru_cache(maxsize=8)
def _track(path: str) -> tuple[np.ndarray, np.ndarray]:
    """One recording's first track resampled to 10 Hz: t (K,) [s] from 0, pos (K, 3) [m]."""
    from swarmrt.dataset.importers import load

    full = real_data_dir() / path
    if not full.is_file():
        raise ValueError(f"recording {full} not found (set SWARMRT_REAL_DATA to the real-data folder)")
    t, pos = load(full).frames(10.0)
    pos = pos[:, 0]
    ok = np.all(np.isfinite(pos), axis=1)
    return t[ok] - t[ok][0], pos[ok]


@dataclass(frozen=True, eq=False)
class Replay:
    """A recorded track as a centre trajectory (see the module docstring). ``name`` from :data:`REPLAYS`."""

    name: str = REPLAY_NAMES[0]
    yaw_deg: float = 0.0
    altitude: float = 1.5  # [m] height of the track's lowest point

    def __post_init__(self) -> None:
        if self.name not in REPLAYS:
            raise ValueError(f"unknown replay {self.name!r} (known: {', '.join(REPLAYS)})")
        spec = REPLAYS[self.name]
        t, pos = _track(spec.path)
        a = np.deg2rad(self.yaw_deg)
        rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        p = (pos - pos[0]) * spec.scale @ rot.T
        p[:, 2] += self.altitude - p[:, 2].min()
        t = t / spec.speed
        object.__setattr__(self, "_tk", t)
        object.__setattr__(self, "_pk", p)
        object.__setattr__(self, "_vk", np.gradient(p, t, axis=0))

    @property
    def duration(self) -> float:
        """Length of the replay [s]."""
        return float(self._tk[-1])

    def __call__(self, t: np.ndarray) -> PVA:
        t = _t(t)
        tk, pk, vk = self._tk, self._pk, self._vk
        tc = np.clip(t, tk[0], tk[-1])
        i = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, tk.size - 2)
        h = (tk[i + 1] - tk[i])[:, None]
        s = (tc[:, None] - tk[i][:, None]) / h
        p0, p1, m0, m1 = pk[i], pk[i + 1], vk[i] * h, vk[i + 1] * h
        pos = (2 * s**3 - 3 * s**2 + 1) * p0 + (s**3 - 2 * s**2 + s) * m0 + (-2 * s**3 + 3 * s**2) * p1
        pos = pos + (s**3 - s**2) * m1
        vel = ((6 * s**2 - 6 * s) * p0 + (3 * s**2 - 4 * s + 1) * m0 + (6 * s - 6 * s**2) * p1) / h
        vel = vel + (3 * s**2 - 2 * s) * m1 / h
        acc = ((12 * s - 6) * p0 + (6 * s - 4) * m0 + (6 - 12 * s) * p1 + (6 * s - 2) * m1) / h**2
        still = (t < tk[0]) | (t > tk[-1])
        vel[still], acc[still] = 0.0, 0.0
        return pos, vel, acc


def replay_triangle(
    recording: int = 0, d_ref: float = 3.0, yaw_deg: float = 0.0, altitude: float = 1.5
) -> tuple[FormationReference, float]:
    """The triangle of side ``d_ref`` [m] whose centre flies ``REPLAYS[REPLAY_NAMES[recording]]``, rotated by
    ``yaw_deg``, lowest point at ``altitude`` [m], and the replay's length [s] (scenario ``triangle-replay``)."""
    if not 0 <= int(recording) < len(REPLAY_NAMES):
        raise ValueError(f"recording {recording}: index into {list(REPLAY_NAMES)}")
    centre = Replay(REPLAY_NAMES[int(recording)], float(yaw_deg), float(altitude))
    return FormationReference(centre, triangle_offsets(d_ref)), centre.duration
