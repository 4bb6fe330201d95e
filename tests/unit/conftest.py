"""Unit-test fixtures."""

from __future__ import annotations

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
