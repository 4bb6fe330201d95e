"""Unit-test fixtures."""

from __future__ import annotations

import pytest


@pytest.fixture
def failsafe_sim():
    """A 3-UAV ``Simulator`` that fails safe after 0.1 s (2 ticks), no force noise, and one pushing
    ``Command`` (3 N along x over hover) to feed it: ``sim, push = failsafe_sim``."""
    from bus_schemas import Command, Header
    from sim.core import Simulator
    from swarmrt.config import load_config

    cfg = load_config(None, ["sim.failsafe_after_s=0.1", "sim.disturbances.noise.enabled=false"])
    push = Command(
        header=Header(src="t", seq=0, stamp=0.0), uav=0, k=0, t=0.0, force=(3.0, 0.0, 9.81), status="ok",
        solve_ms=0.0,
    )  # fmt: skip
    return Simulator(cfg), push
