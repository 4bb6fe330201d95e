"""Configuration of the local DNMPC of one UAV (pydantic; unknown keys and bad values name the key)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

SolverName = Literal["rti", "ipopt", "fatrop", "opti"]


class NmpcWeights(BaseModel):
    """Diagonal least-squares weights of the local problem (see :mod:`swarmrt.nmpc.problem`)."""

    model_config = ConfigDict(extra="forbid")
    pos: float = Field(20.0, gt=0, description="position tracking weight [1/m^2]")
    vel: float = Field(2.0, gt=0, description="velocity tracking weight [s^2/m^2]")
    force: float = Field(0.05, gt=0, description="input effort around the feed-forward [1/N^2]")
    terminal_scale: float = Field(5.0, gt=0, description="terminal state weight = scale x stage weight")
    formation: float = Field(10.0, ge=0, description="weight on C_ij^2 (paper eq. 1) [1/m^2]")
    slack_l1: float = Field(2000.0, gt=0, description="exact-penalty weight on separation slacks [1/m]")
    slack_l2: float = Field(200.0, gt=0, description="quadratic weight on separation slacks [1/m^2]")


class NmpcConfig(BaseModel):
    """Local DNMPC of UAV i.

    Forces are in newtons in the world frame (ENU), gravity not included in ``u`` (see
    :mod:`swarmrt.dynamics`). ``u_min``/``u_max`` are per-axis box bounds on ``u``.
    """

    model_config = ConfigDict(extra="forbid")
    dt: float = Field(0.05, gt=0, le=0.5, description="control period [s]")
    horizon: int = Field(16, ge=4, le=48, description="NMPC horizon N (steps)")
    mass: float = Field(1.0, gt=0, description="nominal mass m_bar [kg]")
    g0: float = Field(9.81, ge=0, description="gravity [m/s^2]")
    max_neighbours: int = Field(2, ge=0, le=16, description="neighbour slots in the problem")
    u_min: tuple[float, float, float] = (-12.0, -12.0, 0.0)
    u_max: tuple[float, float, float] = (12.0, 12.0, 25.0)
    d_min: float = Field(0.5, gt=0, description="minimum separation [m]")
    sep_margin: float = Field(0.05, ge=0, description="margin added to d_min inside the solver [m]")
    stale_after: float = Field(0.3, gt=0, description="a plan older than this is stale [s]")
    stale_margin: float = Field(0.3, ge=0, description="extra separation around a stale neighbour [m]")
    uncertainty_kappa: float = Field(
        2.0, ge=0, description="residual spread -> extra separation: standard deviations (see nmpc.margin)"
    )
    uncertainty_cap: float = Field(0.3, ge=0, description="largest extra separation from the spread [m]")
    solver: SolverName = "rti"
    rti_iterations: int = Field(2, ge=1, le=5, description="max Gauss-Newton iterations per tick (rti)")
    rti_tol: float = Field(
        0.5, ge=0, description="rti: another iteration while a force step exceeds this [N]"
    )
    weights: NmpcWeights = NmpcWeights()

    @model_validator(mode="after")
    def _check_bounds(self) -> NmpcConfig:
        for a, (lo, hi) in enumerate(zip(self.u_min, self.u_max, strict=True)):
            if not lo < hi:
                raise ValueError(f"u_min[{a}]={lo} must be < u_max[{a}]={hi}")
        hover = self.mass * self.g0
        if not self.u_min[2] <= hover <= self.u_max[2]:
            raise ValueError(
                f"hover force {hover:.3f} N is outside [u_min[2], u_max[2]]"
                f" = [{self.u_min[2]}, {self.u_max[2]}]"
            )
        return self
