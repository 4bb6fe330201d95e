"""Unit-test fixtures."""

from __future__ import annotations

import os

import pytest


@pytest.fixture
def failsafe_sim():
    """A 3-UAV ``Simulator`` that fails safe after 0.1 s (2 ticks), no force noise, and ``push(k, uav)``, a
    pushing ``Command`` (3 N along x over hover) of ``uav`` for tick ``k`` to feed it (the sim ages commands by
    their tick): ``sim, push = failsafe_sim``."""
    from bus_schemas import Command, Header
    from sim.core import Simulator
    from swarmrt.config import load_config

    cfg = load_config(None, ["sim.failsafe_after_s=0.1", "sim.disturbances.noise.enabled=false"])

    def push(k: int, uav: int = 0) -> Command:
        return Command(
            header=Header(src="t", seq=k, stamp=k * cfg.nmpc.dt), uav=uav, k=k, t=k * cfg.nmpc.dt,
            force=(3.0, 0.0, 9.81), status="ok", solve_ms=0.0,
        )  # fmt: skip

    return Simulator(cfg), push


def _hypothesis_profile() -> None:
    """One hypothesis profile for every fuzz test: derandomised in CI (reproducible), random with
    ``SWARMRT_FUZZ=N`` (N examples per test), no deadline (a 2-core CI box), no example database."""
    try:
        from hypothesis import HealthCheck, settings
    except ImportError:
        return
    random_run = bool(int(os.environ.get("SWARMRT_FUZZ", "0")))
    settings.register_profile(
        "swarmrt",
        derandomize=not random_run,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    settings.load_profile("swarmrt")


_hypothesis_profile()
