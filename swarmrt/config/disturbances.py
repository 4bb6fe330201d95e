"""Configuration models of the simulator's truth effects (the effects themselves live in :mod:`sim.disturbances`).

Every model is frozen with ``extra="forbid"``; a scalar given for a 3-vector is broadcast to all axes.
Units: kg-relative errors, N, N s/m, m/s, s. The defaults are the ``moderate`` preset.
"""

from __future__ import annotations

from typing import Annotated, Literal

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


Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_broadcast3), AfterValidator(_finite)]
NonNegVec3 = Annotated[tuple[float, float, float], BeforeValidator(_broadcast3), AfterValidator(_nonneg)]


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


class DisturbanceConfig(_Cfg):
    """All truth effects; the defaults are the "moderate" preset. ``DisturbanceConfig.none()`` is all off."""

    mass: MassConfig = MassConfig()
    drag: DragConfig = DragConfig()
    wind: WindConfig = WindConfig()
    noise: ForceNoiseConfig = ForceNoiseConfig()
    downwash: DownwashConfig = DownwashConfig()

    @model_validator(mode="after")
    def _wind_needs_drag(self) -> DisturbanceConfig:
        if self.wind.enabled and not self.drag.enabled:
            raise ValueError(
                "wind.enabled requires drag.enabled (wind acts through drag on air-relative velocity)"
            )
        return self

    @classmethod
    def none(cls) -> DisturbanceConfig:
        off = {"enabled": False}
        return cls(mass=off, drag=off, wind=off, noise=off, downwash=off)

    @classmethod
    def preset(cls, name: str) -> DisturbanceConfig:
        """``"none"`` (world == nominal model) or ``"moderate"`` (the defaults)."""
        if name == "none":
            return cls.none()
        if name == "moderate":
            return cls()
        raise ValueError(f"unknown disturbance preset {name!r}; choose 'none' or 'moderate'")
