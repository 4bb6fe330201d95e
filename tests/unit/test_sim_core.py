import numpy as np


def test_sim_holds_a_missing_command_then_fails_safe_to_hover(failsafe_sim):
    sim, push = failsafe_sim
    sim.step({0: push, 1: push, 2: push})
    sim.step({1: push, 2: push})  # UAV 0 silent: its last force is held ...
    assert sim.u[0, 0] == 3.0 and sim.held == 1
    for _ in range(3):
        sim.step({1: push, 2: push})
    assert sim.u[0, 0] == 0.0 and sim.failsafe_ticks >= 1  # ... then the failsafe hovers it
    np.testing.assert_allclose(sim.u[0], sim.hover)
