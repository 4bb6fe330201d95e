"""The paper's six-scenario dataset (Table II): the published statistics and our scenario presets.

:data:`PAPER_TABLE` holds Table II exactly as published (same dict shape as
:func:`swarmrt.dataset.stats.scenario_stats`). :func:`paper_scenario_config` builds a :class:`RunConfig` whose
closed loop (our simulator + DNMPC, :func:`swarmrt.run.inprocess.run_inprocess`) reproduces a scenario's means:

* path: ``triangle-wander`` (:class:`swarmrt.scenarios.Wander`) with the table's mean speed and turning
  intensity, speed-level spread from the table's speed std and phase shares tuned so the frame labels
  (:mod:`swarmrt.dataset.annotate`) come out near the table's intention counts;
* formation: 3-UAV triangle; L1-Indoor and F2-Complex raise UAV 0 by ``dz`` (downwash on the two below); the
  horizontal side is chosen so that the mean 3D pair distance equals the table's mean;
* environment: disturbance strengths per site (urban gusty, indoor calm air but strong downwash, factory
  moderate, rural open and windy);
* duration = frames / 10 Hz; ``nmpc.d_min`` well below the spacing.

Frames are the 20 Hz control ticks taken every 2nd (``FRAME_RATE_HZ`` = 10); see :func:`record_frames`.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarmrt.config import RunConfig
from swarmrt.dataset.annotate import swarm_annotations
from swarmrt.dataset.stats import scenario_stats
from swarmrt.dataset.table2 import PAPER_TABLE
from swarmrt.dynamics import mean_acceleration

FRAME_RATE_HZ = 10.0


SCENARIO_NAMES = tuple(PAPER_TABLE)

_OFF = {"enabled": False}
# Disturbance environments (sim.disturbances.DisturbanceConfig trees).
ENVIRONMENTS: dict[str, dict] = {
    "urban": {  # street canyons: gusty wind, turbulence-like force noise
        "mass": {"mass_error": 0.05},
        "drag": {"k": 0.1},
        "wind": {"mean": [2.0, 1.0, 0.0], "sigma": [1.0, 1.0, 0.3], "tau": 1.5},
        "noise": {"std": 0.3},
        "downwash": {"enabled": True},
    },
    "lab": {  # indoor: calm air, strong downwash between stacked UAVs
        "mass": {"mass_error": 0.03},
        "drag": {"k": 0.1},
        "wind": _OFF,
        "noise": {"std": 0.1},
        "downwash": {"enabled": True, "amplitude": 4.0, "width": 1.0, "height": 1.0},
    },
    "factory": {  # large halls: light drafts, moderate noise
        "mass": {"mass_error": 0.05},
        "drag": {"k": 0.1},
        "wind": {"mean": [0.5, 0.0, 0.0], "sigma": 0.5, "tau": 2.0},
        "noise": {"std": 0.25},
        "downwash": {"enabled": True},
    },
    "rural": {  # open field: strong steady wind with long gusts
        "mass": {"mass_error": 0.05},
        "drag": {"k": 0.1},
        "wind": {"mean": [4.0, 2.0, 0.0], "sigma": [1.5, 1.5, 0.5], "tau": 3.0},
        "noise": {"std": 0.2},
        "downwash": {"enabled": True},
    },
}


@dataclass(frozen=True)
class ScenarioPreset:
    """Our reproduction of one Table II scenario (parameters of ``triangle-wander`` + environment)."""

    environment: str
    altitude: float  # [m] centre height
    climb: float  # [m] std of the height levels
    dz: float = 0.0  # [m] UAV 0 above the other two
    distance: float | None = None  # [m] mean 3D pair distance of the layout (None: the table's mean)
    speed_mean: float | None = None  # [m/s] (None: the table's mean)
    curvature_mean: float | None = None  # [1/m] (None: the table's mean)
    path: Mapping[str, float] = field(default_factory=dict)  # further triangle-wander params
    d_min: float = 0.5  # [m] nmpc.d_min


# Phase shares (accel_frac / decel_frac) and level spreads (speed_std / curvature_std): tuned on the
# reference paths (a few multiplicative target/measured iterations) so that the intention shares and the
# stds of seeds 0..7 average to the table's. Means come from the table; the closed loop adds +1..4 % to the
# turning intensity (force noise in ||v x a||), within the 10 % target, so no correction is applied.
PRESETS: dict[str, ScenarioPreset] = {
    "U1-Dense": ScenarioPreset("urban", 8.0, 0.5, path={
        "accel": 0.8, "accel_frac": 0.19, "decel_frac": 0.40, "speed_std": 0.543, "curvature_std": 0.094}),
    "U2-Sparse": ScenarioPreset("urban", 12.0, 0.6, path={
        "accel": 0.8, "accel_frac": 0.168, "decel_frac": 0.299, "speed_std": 0.62, "curvature_std": 0.082}),
    "L1-Indoor": ScenarioPreset("lab", 1.8, 0.15, dz=0.5, path={
        "accel": 0.6, "accel_frac": 0.164, "decel_frac": 0.337, "speed_std": 0.436, "curvature_std": 0.135}),
    "F1-Large": ScenarioPreset("factory", 4.0, 0.3, path={
        "accel": 0.9, "accel_frac": 0.188, "decel_frac": 0.258, "speed_std": 0.709, "curvature_std": 0.069}),
    "F2-Complex": ScenarioPreset("factory", 4.0, 0.3, dz=0.3, path={
        "accel": 0.9, "accel_frac": 0.188, "decel_frac": 0.22, "speed_std": 0.638, "curvature_std": 0.089}),
    "R1-Open": ScenarioPreset("rural", 15.0, 1.0, path={
        "accel": 1.0, "accel_frac": 0.169, "decel_frac": 0.307, "speed_std": 0.83, "curvature_std": 0.054}),
}  # fmt: skip


def formation_side(mean_distance: float, dz: float = 0.0) -> float:
    """Horizontal triangle side s [m] with mean 3D pair distance ``(2 sqrt(s^2 + dz^2) + s) / 3`` = target."""
    if dz == 0.0:
        return float(mean_distance)
    lo, hi = 0.0, float(mean_distance)
    for _ in range(60):
        s = 0.5 * (lo + hi)
        lo, hi = (s, hi) if (2.0 * np.hypot(s, dz) + s) / 3.0 < mean_distance else (lo, s)
    return 0.5 * (lo + hi)


def path_seed(name: str, seed: int) -> int:
    """Trajectory seed of scenario ``name`` for dataset seed ``seed`` (distinct paths per scenario)."""
    return (zlib.crc32(name.encode()) % 100_000) * 1000 + int(seed)


def scenario_params(name: str, seed: int = 0, frames: int | None = None) -> dict[str, float | int]:
    """``triangle-wander`` parameters of scenario ``name`` (duration = frames / FRAME_RATE_HZ)."""
    if name not in PRESETS:
        raise KeyError(f"unknown paper scenario {name!r}; known: {', '.join(SCENARIO_NAMES)}")
    row, pre = PAPER_TABLE[name], PRESETS[name]
    frames = row["frames"] if frames is None else int(frames)
    dist = pre.distance if pre.distance is not None else row["inter_uav_distance_m"]["mean"]
    params: dict[str, float | int] = {
        "d_ref": formation_side(dist, pre.dz),
        "dz": pre.dz,
        "seed": path_seed(name, seed),
        "duration": frames / FRAME_RATE_HZ,
        "speed_mean": pre.speed_mean if pre.speed_mean is not None else row["speed_mps"]["mean"],
        "speed_std": row["speed_mps"]["std"],
        "curvature_mean": (
            pre.curvature_mean if pre.curvature_mean is not None else row["turning_intensity_inv_m"]["mean"]
        ),
        "curvature_std": row["turning_intensity_inv_m"]["std"],
        "altitude": pre.altitude,
        "climb": pre.climb,
    }
    params.update(pre.path)
    return params


def paper_scenario_config(
    name: str, seed: int = 0, frames: int | None = None, overrides: Mapping[str, Any] | None = None
) -> RunConfig:
    """RunConfig of Table II scenario ``name`` (``frames`` overrides the table's frame number).

    ``overrides``: a nested dict merged over the generated tree (e.g. ``{"nmpc": {"horizon": 12}}``).
    """
    params = scenario_params(name, seed, frames)
    pre = PRESETS[name]
    tree: dict[str, Any] = {
        "swarm": name.replace(" ", "_"),
        "clock": "lockstep",
        "duration_s": params["duration"],
        "seed": int(seed),
        "scenario": {"name": "triangle-wander", "params": params},
        "nmpc": {"d_min": pre.d_min},
        "sim": {"disturbances": ENVIRONMENTS[pre.environment]},
    }
    if overrides:
        tree = _merge(tree, overrides)
    return RunConfig.model_validate(tree)


def _merge(a: dict, b: Mapping) -> dict:
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, Mapping) and isinstance(out.get(k), dict) else v
    return out


@dataclass(frozen=True)
class Frames:
    """10 Hz frames of a run: t (K,), pos / vel / acc (K, M, 3) [s, m, m/s, m/s^2]."""

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    rate_hz: float


def record_frames(rec: Any, rate_hz: float = FRAME_RATE_HZ, n_frames: int | None = None) -> Frames:
    """Downsample a :class:`swarmrt.run.inprocess.RunRecord` (control rate, period dt) to ``rate_hz`` frames.

    Every ``step = round(1 / (dt rate_hz))``-th tick is kept (ticks 0, 2, 4, ... at 20 Hz -> 10 Hz); ``acc``
    is the mean acceleration over the control period that starts at the frame, ``(v_{k+1} - v_k) / dt``
    (the last tick repeats the one before) -- the same definition as ``swarmrt.dataset.generate``.
    """
    t = np.asarray(rec.t, dtype=float)
    vel_c = np.asarray(rec.vel, dtype=float)
    if t.size < 2:
        raise ValueError("record_frames needs at least 2 control ticks")
    dt = float(np.median(np.diff(t)))
    step = max(1, int(round(1.0 / (dt * rate_hz))))
    if abs(step * dt * rate_hz - 1.0) > 1e-6:
        raise ValueError(f"frame rate {rate_hz} Hz is not a divisor of the control rate {1 / dt:.6g} Hz")
    acc_c = np.empty_like(vel_c)
    acc_c[:-1] = mean_acceleration(vel_c[:-1], vel_c[1:], dt)
    acc_c[-1] = acc_c[-2]
    idx = np.arange(0, t.size, step)[:n_frames]
    return Frames(t[idx], np.asarray(rec.pos, dtype=float)[idx], vel_c[idx], acc_c[idx], rate_hz)


def frames_stats(fr: Frames) -> dict:
    """Annotate (formation centroid) and compute the Table II statistics of ``fr``."""
    intention, sector = swarm_annotations(fr.pos, fr.vel, fr.rate_hz)
    return scenario_stats(fr.pos, fr.vel, fr.acc, fr.rate_hz, intention, sector)


def run_paper_scenario(name: str, seed: int = 0, frames: int | None = None) -> tuple[Frames, dict]:
    """Closed loop (in-process) of scenario ``name`` -> (10 Hz frames, statistics)."""
    from swarmrt.run.inprocess import run_inprocess

    fr = record_frames(run_inprocess(paper_scenario_config(name, seed, frames)))
    return fr, frames_stats(fr)
