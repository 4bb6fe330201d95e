import numpy as np

from swarmrt.config import load_config


def test_sim_holds_a_missing_command_then_fails_safe_to_hover():
    from bus_schemas import Command, Header
    from sim.core import Simulator

    cfg = load_config(None, ["sim.failsafe_after_s=0.1", "sim.disturbances.noise.enabled=false"])
    sim = Simulator(cfg)
    push = Command(
        header=Header(src="t", seq=0, stamp=0.0),
        uav=0,
        k=0,
        t=0.0,
        force=(3.0, 0.0, 9.81),
        status="ok",
        solve_ms=0.0,
    )
    sim.step({0: push, 1: push, 2: push})
    sim.step({1: push, 2: push})  # UAV 0 silent: its last force is held ...
    assert sim.u[0, 0] == 3.0 and sim.held == 1
    for _ in range(3):
        sim.step({1: push, 2: push})
    assert sim.u[0, 0] == 0.0 and sim.failsafe_ticks >= 1  # ... then the failsafe hovers it
    np.testing.assert_allclose(sim.u[0], sim.hover)
