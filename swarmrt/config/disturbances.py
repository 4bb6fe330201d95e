"""Configuration models of the simulator's truth effects (the effects themselves live in :mod:`sim.disturbances`).

Every model is frozen with ``extra="forbid"``; a scalar given for a 3-vector is broadcast to all axes.
Units: kg-relative errors, N, N s/m, N s^2/m^2, m/s, s. The defaults are the ``moderate`` preset; the
second-round effects (sensor noise and delay, actuator lag, quadratic and rotor drag, the position-keyed wind
field, the wake's rise and decay) are off in it and on in the ``regime2`` preset (:data:`REGIME2`, docs/RESIDUAL.md
"Second-round simulator regime"). A tree may name a preset and override parts of it:
``{preset: regime2, actuator: {tau: 0.02}}`` (``--set sim.disturbances.preset=regime2``).
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

import numpy as np
from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator


def _broadcast3(v: object) -> object:
    if isinstance(v, (int, float)) and not isinstance(v, bool):
        try:
            return (float(v),) * 3
        except OverflowError:
            raise ValueError("too large for a float") from None
    return v


def _finite(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if not all(np.isfinite(c) for c in v):
        raise ValueError(f"components must be finite, got {v}")
    return v


def _nonneg(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if any(not np.isfinite(c) or c < 0 for c in v):
        raise ValueError(f"components must be finite and >= 0, got {v}")
    return v


def _positive(v: tuple[float, float, float]) -> tuple[float, float, float]:
    if any(not np.isfinite(c) or c <= 0 for c in v):
        raise ValueError(f"components must be finite and > 0, got {v}")
    return v


Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_broadcast3), AfterValidator(_finite)]
NonNegVec3 = Annotated[tuple[float, float, float], BeforeValidator(_broadcast3), AfterValidator(_nonneg)]
PosVec3 = Annotated[tuple[float, float, float], BeforeValidator(_broadcast3), AfterValidator(_positive)]


class _Cfg(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MassConfig(_Cfg):
    enabled: bool = True
    mass_error: float = Field(0.05, gt=-1.0)  # relative, m_true = m_bar (1 + mass_error)
    mass_error_std: float = Field(0.0, ge=0.0)  # per-UAV spread of the relative error
    thrust_gain: float = Field(1.0, gt=0.0)  # applied force = thrust_gain * u


class DragConfig(_Cfg):
    enabled: bool = True
    k: NonNegVec3 = (0.1, 0.1, 0.1)  # [N s/m] per axis


class WindConfig(_Cfg):
    enabled: bool = True
    mean: Vec3 = (1.0, 0.0, 0.0)  # [m/s]
    sigma: NonNegVec3 = (0.5, 0.5, 0.5)  # [m/s] stationary gust std per axis
    tau: float = Field(2.0, gt=0.0)  # [s] gust time constant
    shared: bool = True  # one gust process for the whole swarm (uniform field)
    stationary_start: bool = True  # g(0) ~ N(0, sigma^2), else g(0) = 0


class ForceNoiseConfig(_Cfg):
    enabled: bool = True
    std: NonNegVec3 = (0.2, 0.2, 0.2)  # [N] Gaussian std, or Cauchy scale
    distribution: Literal["gaussian", "cauchy"] = "gaussian"
    resample: Literal["tick", "substep"] = "tick"
    clip: float | None = Field(None, gt=0.0)  # [N] per-component clip, None = off (Gaussian only)

    @model_validator(mode="after")
    def _cauchy_needs_bound(self) -> ForceNoiseConfig:
        if self.enabled and self.distribution == "cauchy" and self.clip is None:
            raise ValueError(
                "clip: Cauchy noise has no variance; give a physical bound in N (e.g. clip: 5.0)"
            )
        return self


class DownwashConfig(_Cfg):
    """Inter-UAV downwash (see :class:`Downwash`); off by default so existing presets are unchanged."""

    enabled: bool = False
    amplitude: float = Field(2.0, ge=0.0)  # [N] downward force directly under a neighbour at dz -> 0+
    width: float = Field(0.6, gt=0.0)  # [m] horizontal e-folding radius of the wake (Gaussian)
    height: float = Field(1.0, gt=0.0)  # [m] vertical decay scale, 1 / (1 + (dz/height)^2)
    onset: float = Field(0.1, gt=0.0)  # [m] vertical onset scale, 1 - exp(-(dz/onset)^2)
    repulsion: float = Field(0.0, ge=0.0)  # [N] horizontal proximity repulsion at r -> 0 (0 = off)
    repulsion_width: float = Field(0.5, gt=0.0)  # [m] e-folding distance of the repulsion
    # wake dynamics (sim.wake): the force follows the static field above through a first-order filter, time
    # constant tau_rise while it grows and tau_decay while it fades; both 0: instantaneous (the static model)
    tau_rise: float = Field(0.0, ge=0.0, le=5.0)  # [s]
    tau_decay: float = Field(0.0, ge=0.0, le=5.0)  # [s]


class SensorConfig(_Cfg):
    """What the agents receive (:mod:`sim.sensing`): the true (p, v) plus i.i.d. Gaussian noise drawn once per
    tick, ``delay_ticks`` control periods old (an estimator's latency). Off by default."""

    enabled: bool = False
    pos_std: float = Field(0.0, ge=0.0)  # [m]
    vel_std: float = Field(0.0, ge=0.0)  # [m/s]
    delay_ticks: int = Field(0, ge=0, le=20)  # [ticks]


class ActuatorConfig(_Cfg):
    """First-order lag from the commanded to the applied force (:mod:`sim.actuator`), per world axis."""

    enabled: bool = False
    tau: PosVec3 = (0.035, 0.035, 0.025)  # [s] time constants (x, y: attitude loop; z: thrust)


class AeroConfig(_Cfg):
    """Quadratic drag and thrust-dependent rotor drag on the air-relative velocity (:mod:`sim.aero`)."""

    enabled: bool = False
    quadratic: NonNegVec3 = (0.04, 0.04, 0.06)  # [N s^2/m^2] F = -c * |v_rel| * v_rel per axis
    rotor: float = Field(0.3, ge=0.0)  # [N s/m] at hover thrust; scales with |u| / (m_bar g0)


class WindFieldConfig(_Cfg):
    """Position-keyed mean wind (:mod:`sim.aero`): power-law shear with height and a building's wake."""

    enabled: bool = False
    ref_speed: float = Field(3.0, ge=0.0, le=50.0)  # [m/s] horizontal wind at z_ref
    direction_deg: float = Field(0.0, ge=-360.0, le=360.0)  # [deg] direction it blows to, from +x (ENU)
    z_ref: float = Field(10.0, gt=0.0)  # [m]
    shear_alpha: float = Field(0.25, ge=0.0, le=1.0)  # speed (z / z_ref)^alpha
    z_min: float = Field(0.3, gt=0.0)  # [m] below it the speed of z_min
    building_xy: tuple[float, float] = (-12.0, 0.0)  # [m] centre of the (cylindrical) building
    building_radius: float = Field(3.0, ge=0.0)  # [m] 0: no building
    building_height: float = Field(8.0, gt=0.0)  # [m]
    wake_length: float = Field(15.0, gt=0.0)  # [m] downstream e-folding length of the wake
    wake_deficit: float = Field(0.8, ge=0.0, le=1.0)  # share of the wind removed in the wake's core
    wake_downdraft: float = Field(0.5, ge=0.0, le=10.0)  # [m/s] downward air velocity in the wake's core


class DisturbanceConfig(_Cfg):
    """All truth effects; the defaults are the "moderate" preset. ``DisturbanceConfig.none()`` is all off."""

    mass: MassConfig = MassConfig()
    drag: DragConfig = DragConfig()
    wind: WindConfig = WindConfig()
    noise: ForceNoiseConfig = ForceNoiseConfig()
    downwash: DownwashConfig = DownwashConfig()
    sensor: SensorConfig = SensorConfig()
    actuator: ActuatorConfig = ActuatorConfig()
    aero: AeroConfig = AeroConfig()
    wind_field: WindFieldConfig = WindFieldConfig()

    @model_validator(mode="before")
    @classmethod
    def _expand_preset(cls, data: Any) -> Any:
        """A preset name, or a tree with ``preset: NAME``, becomes that preset's tree (the rest overrides it)."""
        if isinstance(data, str):
            data = {"preset": data}
        if not isinstance(data, dict) or "preset" not in data:
            return data
        rest = {k: v for k, v in data.items() if k != "preset"}
        name = data["preset"]
        if name not in PRESETS:
            raise ValueError(f"preset: unknown disturbance preset {name!r}; choose {', '.join(PRESETS)}")
        return _merge(cls.preset(name).model_dump(), rest)

    @model_validator(mode="after")
    def _wind_needs_drag(self) -> DisturbanceConfig:
        if self.wind.enabled and not self.drag.enabled:
            raise ValueError(
                "wind.enabled requires drag.enabled (wind acts through drag on air-relative velocity)"
            )
        if self.wind_field.enabled and not (self.drag.enabled or self.aero.enabled):
            raise ValueError(
                "wind_field.enabled requires drag.enabled or aero.enabled (it acts through drag)"
            )
        return self

    @classmethod
    def none(cls) -> DisturbanceConfig:
        off = {"enabled": False}
        return cls(mass=off, drag=off, wind=off, noise=off, downwash=off)

    @classmethod
    def preset(cls, name: str) -> DisturbanceConfig:
        """``"none"`` (world == nominal model), ``"moderate"`` (the defaults) or ``"regime2"`` (:data:`REGIME2`)."""
        if name == "none":
            return cls.none()
        if name == "moderate":
            return cls()
        if name == "regime2":
            return cls.model_validate(REGIME2)
        raise ValueError(f"unknown disturbance preset {name!r}; choose {', '.join(PRESETS)}")


PRESETS = ("none", "moderate", "regime2")

# The second-round regime: where the future residual differs from the present one. Magnitudes measured by
# ``python -m swarmrt.bench.regime`` (docs/RESIDUAL.md, "Second-round simulator regime").
REGIME2: dict[str, Any] = {
    "mass": {"mass_error": 0.05},
    "drag": {"k": 0.1},
    "wind": {"mean": 0.0, "sigma": 0.5, "tau": 2.0},  # gusts on top of the field's mean wind
    "noise": {"std": 0.1},
    "downwash": {"enabled": True, "amplitude": 4.5, "width": 0.5, "height": 1.0, "onset": 0.1,
                 "tau_rise": 0.08, "tau_decay": 0.15},
    "sensor": {"enabled": True, "pos_std": 0.005, "vel_std": 0.02, "delay_ticks": 1},
    "actuator": {"enabled": True, "tau": [0.035, 0.035, 0.025]},
    "aero": {"enabled": True, "quadratic": [0.04, 0.04, 0.06], "rotor": 0.3},
    "wind_field": {"enabled": True},
}  # fmt: skip


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``base`` with ``over`` merged in, nested mappings key by key."""
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out
