"""Configuration models: the run config (:mod:`.run`) and the simulator's disturbance models
(:mod:`.disturbances`). Every model is pydantic with ``extra="forbid"``, so errors name the key."""

from swarmrt.config.disturbances import DisturbanceConfig
from swarmrt.config.run import (
    AgentConfig,
    BusSection,
    ConfigError,
    LaunchSection,
    ResidualChoice,
    RunConfig,
    ScenarioConfig,
    SimConfig,
    SupervisorConfig,
    dump_config,
    format_validation_error,
    load_config,
    parse_overrides,
)

__all__ = [
    "AgentConfig",
    "BusSection",
    "LaunchSection",
    "ConfigError",
    "DisturbanceConfig",
    "ResidualChoice",
    "RunConfig",
    "ScenarioConfig",
    "SimConfig",
    "SupervisorConfig",
    "dump_config",
    "format_validation_error",
    "load_config",
    "parse_overrides",
]
