"""Run configuration: one pydantic tree, loaded from YAML with ``--set key=value`` overrides.

Errors name the offending key (``nmpc.horizon: Input should be less than or equal to 48``); unknown keys
are rejected everywhere (``extra="forbid"``). ``--set`` values are parsed as YAML scalars/lists, so
``--set links.default.loss=0.2``, ``--set nmpc.solver=ipopt``, ``--set scenario.params.speed=3``.
"""

from __future__ import annotations

import inspect
from importlib import resources
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from swarmrt.config.disturbances import DisturbanceConfig
from swarmrt.config.security import SecuritySection
from swarmrt.config.vehicle import VehicleSection
from swarmrt.linkemu import LinkConfig
from swarmrt.nmpc.config import NmpcConfig
from swarmrt.residual import NO_CHECKPOINT, shipped_checkpoint
from swarmrt.scenarios import SCENARIOS, Scenario, make_scenario


class ConfigError(ValueError):
    """A bad config: the message names the key."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ScenarioConfig(_Strict):
    """Named scenario from :data:`swarmrt.scenarios.SCENARIOS` and keyword overrides of its factory."""

    name: str = "triangle-circle"
    params: dict[str, Annotated[float, Field(allow_inf_nan=False)] | int] = {}

    @model_validator(mode="after")
    def _known(self) -> ScenarioConfig:
        if self.name not in SCENARIOS:
            raise ValueError(f"unknown scenario {self.name!r}; known: {', '.join(sorted(SCENARIOS))}")
        known = set(inspect.signature(SCENARIOS[self.name]).parameters)
        for key in self.params:
            if key not in known:
                raise ValueError(
                    f"params.{key}: not a parameter of {self.name} (known: {', '.join(sorted(known))})"
                )
        try:
            make_scenario(self.name, **self.params)
        except (TypeError, ValueError, ArithmeticError) as exc:
            raise ValueError(f"params: {exc}") from None
        return self


class SimConfig(_Strict):
    substeps: int = Field(10, ge=1, description="integration substeps per control period")
    disturbances: DisturbanceConfig = DisturbanceConfig()
    lockstep_timeout_s: float = Field(1.0, gt=0, description="wall time to wait for a command before holding")
    startup_timeout_s: float = Field(30.0, gt=0, description="wall time to wait for every process")
    x0_jitter: float = Field(
        0.0, ge=0, description="std of a seeded random offset of every UAV's start position [m]"
    )
    failsafe_after_s: float = Field(
        0.5,
        gt=0,
        description="sim time without a fresh command after which a UAV's flight controller holds its "
        "position (sim.failsafe)",
    )
    failsafe_on_agent_loss: bool = Field(
        True,
        description="enter the position-hold failsafe at once when a UAV's agent liveliness token goes "
        "(processes only), instead of after failsafe_after_s",
    )
    max_thrust_n: float = Field(
        31.0,
        gt=0,
        le=1e4,
        description="vehicle limit: max collective thrust [N] (default covers the NMPC box, |(12,12,25)| = 30.2 N)",
    )
    max_tilt_deg: float = Field(
        60.0, gt=0, lt=90, description="vehicle limit: max angle between the thrust and world z [deg]"
    )


ResidualName = Literal["zero", "hold", "dob", "l1", "gp", "dnn", "gpt", "diffusion", "diffusion-fast", "gp+dob", "dnn+dob", "gpt+dob", "diffusion+dob"]  # fmt: skip


class ResidualChoice(_Strict):
    """One UAV's residual model, overriding ``agent.residual`` / ``agent.residual_ckpt``."""

    model: ResidualName = "zero"
    ckpt: str | None = Field(None, description="checkpoint path (None: the shipped one for the model)")


class AgentConfig(_Strict):
    predictor: Literal["cv", "learned"] = Field(
        "cv", description="neighbour predictor: cv (constant velocity) or learned (agent.predictor_ckpt)"
    )
    predictor_ckpt: str | None = Field(
        None,
        description="learned predictor checkpoint (None: the shipped swarmrt/predictor/checkpoints/ours.pt)",
    )
    reference: Literal["scenario", "predicted"] = Field(
        "scenario",
        description="scenario: fly the scenario's reference; predicted: every UAV but agent.leader follows the "
        "leader's predicted track offset by its formation slot (docs/PREDICTION.md, 'In the loop')",
    )
    reference_predictor: Literal["oracle", "cv", "ukf", "tcn", "ours", "ours-ddim"] = Field(
        "ours",
        description="with reference: predicted, the leader's 12-frame forecast (oracle: its true path)",
    )
    leader: int = Field(0, ge=0, description="with reference: predicted, the UAV the others follow")
    residual: ResidualName = Field(
        "zero",
        description="residual model Delta-hat: zero (nominal DNMPC), hold, dob (low-pass disturbance observer), "
        "l1 (L1-adaptive estimate), gp, dnn, gpt, diffusion (DM-NMPC), diffusion-fast (fast sampler), "
        "<model>+dob (learned residual on the DOB, docs/RESIDUAL.md)",
    )
    residual_ckpt: str | None = Field(
        None, description="checkpoint of a learned residual (None: swarmrt/residual/checkpoints/<model>.pt)"
    )
    residual_per_uav: dict[int, ResidualChoice] = Field(
        {}, description="per-UAV overrides, e.g. {0: {model: gp, ckpt: gp.pt}}"
    )
    torch_threads: int = Field(1, ge=1, le=64, description="torch intra-op threads per agent process")
    residual_max_n: float | None = Field(
        6.0, gt=0, description="a forecast with any |Delta-hat_k| above this [N] is rejected (zero that tick)"
    )
    residual_fallback: bool = Field(
        False, description="if torch or the checkpoint is missing, fly nominal (zero) with a warning"
    )
    max_neighbours: int | None = Field(None, ge=1, description="nearest neighbours kept (None: all)")
    deadline_ms: float | None = Field(None, gt=0, description="tick compute budget (None: control period)")
    status_every: int = Field(10, ge=1, description="publish AgentStatus every this many ticks")
    plan_wait_s: float = Field(0.5, gt=0, description="lockstep: wall time to wait for neighbours' plans")
    vehicle_lost_after_s: float = Field(
        0.5,
        gt=0,
        le=60,
        description="wall time without a vehicle state after which the agent declares the vehicle lost and "
        "stops commanding (lockstep adds sim.lockstep_timeout_s: the sim may be waiting for a slow agent); a "
        "vehicle whose link signal goes (the sim's liveliness) is lost at once",
    )
    rejoin_steady_s: float = Field(
        2.0,
        ge=0,
        le=60,
        description="after its vehicle was lost in flight and is back, the agent holds where it is until the "
        "vehicle has answered this long without a loss, then flies the mission again (0: at once; a flapping "
        "link otherwise has it chase its slot at full tilt between losses, agents/process.py)",
    )


class SupervisorConfig(_Strict):
    print_every_s: float = Field(1.0, gt=0, description="live status line period (wall)")
    final_timeout_s: float = Field(10.0, gt=0, description="wait for the agents' final reports")
    flush_every_s: float = Field(
        1.0, gt=0, description="ticks.csv rows are flushed to disk this often (wall or sim time, first)"
    )
    checkpoint_every_s: float = Field(
        2.0, gt=0, description="metrics.json is rewritten (atomically, running) this often (wall or sim)"
    )
    degraded_formation_rmse_m: float = Field(
        0.10, gt=0, description="verdict 'degraded' when the formation RMSE is above this [m]"
    )
    mcap: bool = Field(
        True, description="record run.mcap (Foxglove schemas + the wire messages; swarmrt.run.mcaplog)"
    )
    live_port: int | None = Field(
        None, ge=0, le=65535, description="serve run.mcap's channels live (Foxglove WebSocket) on this port"
    )
    live_host: str = Field("127.0.0.1", description="the live view's bind address (loopback by default)")


class BusSection(_Strict):
    base_port: int = Field(0, ge=0, le=65000, description="first loopback port (0: pick free ports)")
    zenoh_config: str | None = Field(
        None, description="zenoh JSON5 file for deployments (overrides loopback)"
    )


class LaunchSection(_Strict):
    """How ``swarmrt run`` treats a crashed agent (a child that exits non-zero or is killed by a signal).

    ``never``: the run fails (exit 1) and the others are stopped. ``on-failure``: the agent is started again
    after ``restart_delay_s``, at most ``max_restarts`` times per UAV, with the same id, config and port; its
    vehicle is held by the sim's failsafe meanwhile and it rejoins with a new sender epoch. The sim and the
    supervisor are not restarted by the launcher (a dead sim ends the run; a supervisor restarted by hand
    resumes its folder)."""

    restart: Literal["never", "on-failure"] = "never"
    max_restarts: int = Field(3, ge=0, le=100, description="restarts per agent before the run fails")
    restart_delay_s: float = Field(
        0.5, ge=0, le=60, description="wall time before a crashed agent is restarted"
    )


class RunConfig(_Strict):
    swarm: str = Field("default", pattern=r"^[A-Za-z0-9_\-]+$")
    clock: Literal["lockstep", "realtime"] = "lockstep"
    duration_s: float = Field(30.0, gt=0, allow_inf_nan=False, description="simulated time [s]")
    seed: int = 0
    scenario: ScenarioConfig = ScenarioConfig()
    nmpc: NmpcConfig = NmpcConfig()
    sim: SimConfig = SimConfig()
    agent: AgentConfig = AgentConfig()
    supervisor: SupervisorConfig = SupervisorConfig()
    links: LinkConfig = LinkConfig()
    bus: BusSection = BusSection()
    launch: LaunchSection = LaunchSection()
    security: SecuritySection = SecuritySection()
    vehicle: VehicleSection = VehicleSection()

    @model_validator(mode="after")
    def _separation_margins(self) -> RunConfig:
        """The formation's closest pair (d_ref_ij of the base offsets) must exceed nmpc.d_min + sep_margin:
        otherwise the separation constraint and the formation fight at every tick."""
        sc = self.build_scenario()
        if sc.n_uav < 2:
            return self
        d = sc.reference.d_ref()
        d = d[np.triu_indices(sc.n_uav, 1)]
        d = d[np.isfinite(d) & (d > 0)]
        if not d.size:
            return self
        need = self.nmpc.d_min + self.nmpc.sep_margin
        closest = float(d.min())
        if closest <= need:
            key = f"scenario {self.scenario.name}"
            if "d_ref" in self.scenario.params:
                key = "scenario.params.d_ref"
            how = "below" if closest < need else "not above"
            raise ValueError(
                f"{key}: {closest:.3g} m (the formation's closest pair) is {how} nmpc.d_min + "
                f"nmpc.sep_margin = {need:.3g} m"
            )
        return self

    def residual_for(self, uav: int) -> ResidualChoice:
        """UAV ``uav``'s residual model and checkpoint (a learned model without ``ckpt`` gets the shipped
        ``swarmrt/residual/checkpoints/<model>.pt``)."""
        choice = self.agent.residual_per_uav.get(uav) or ResidualChoice(
            model=self.agent.residual, ckpt=self.agent.residual_ckpt
        )
        if choice.ckpt is None and choice.model not in NO_CHECKPOINT:
            choice = ResidualChoice(model=choice.model, ckpt=str(shipped_checkpoint(choice.model)))
        return choice

    def build_scenario(self) -> Scenario:
        return make_scenario(self.scenario.name, **self.scenario.params)

    @property
    def n_uav(self) -> int:
        return self.build_scenario().n_uav

    @property
    def steps(self) -> int:
        return int(round(self.duration_s / self.nmpc.dt))


def _set_dotted(tree: dict, dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = tree
    for p in parts[:-1]:
        child = node.get(p)
        if child is None:
            child = node[p] = {}
        if not isinstance(child, dict):
            raise ConfigError(f"--set {dotted}: {p!r} is not a section")
        node = child
    node[parts[-1]] = value


def parse_overrides(items: list[str] | None) -> list[tuple[str, Any]]:
    out = []
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--set expects key=value, got {item!r}")
        try:
            value = yaml.safe_load(raw) if raw.strip() else None
        except yaml.YAMLError as exc:
            raise ConfigError(f"--set {key.strip()}: not a YAML value ({str(exc).splitlines()[0]})") from None
        out.append((key.strip(), value))
    return out


def format_validation_error(exc: ValidationError) -> str:
    lines = []
    for e in exc.errors():
        loc = ".".join(str(p) for p in e["loc"] if not str(p).startswith("function-"))
        if not loc and e["type"] == "value_error":  # a cross-check of several keys: its message names them
            lines.append(str(e["msg"]).removeprefix("Value error, "))
            continue
        lines.append(f"{loc or '<root>'}: {e['msg']}")
    return "; ".join(lines)


def read_yaml_mapping(path: str | Path, what: str = "file") -> dict:
    """The YAML mapping in ``path``; a :class:`ConfigError` naming the file when it is missing, not YAML, or
    not a mapping at the top."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} not found: {path}")
    try:
        tree = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(tree, dict):
        raise ConfigError(f"{path}: top level must be a mapping")
    return tree


def load_config(
    path: str | Path | None = None, overrides: list[str] | None = None, preset: str | None = None
) -> RunConfig:
    """YAML file (or packaged preset, or defaults) + ``key=value`` overrides -> validated RunConfig."""
    tree: dict = {}
    if preset is not None:
        text = resources.files("swarmrt.presets").joinpath(f"{preset}.yaml").read_text()
        tree = yaml.safe_load(text) or {}
    if path is not None:
        tree = read_yaml_mapping(path, "config file")
    for key, value in parse_overrides(overrides):
        _set_dotted(tree, key, value)
    try:
        return RunConfig.model_validate(tree)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc)) from None


def dump_config(cfg: RunConfig) -> str:
    return yaml.safe_dump(cfg.model_dump(mode="json"), sort_keys=False)
