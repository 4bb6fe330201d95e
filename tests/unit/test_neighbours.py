import numpy as np

from swarmrt.neighbours import NeighbourInput, align_neighbour, select_slots
from swarmrt.trajectory import Trajectory4D

KW = dict(dt=0.05, horizon=8, d_min=0.5, sep_margin=0.05, stale_after=0.3, stale_margin=0.3)


def moving_plan(t0):
    pos = np.column_stack([1.0 + 0.1 * np.arange(17), np.zeros(17), np.full(17, 2.0)])  # 2 m/s along x
    return Trajectory4D.from_grid(t0, 0.05, pos)


def test_delayed_plan_is_shifted_by_exactly_its_age():
    plan = moving_plan(t0=5.0)
    for age_ticks in range(0, 5):
        t = 5.0 + 0.05 * age_ticks
        a = align_neighbour(NeighbourInput(1, plan, d_ref=1.5), t, **KW)
        np.testing.assert_allclose(a.pos, plan.pos[age_ticks : age_ticks + 9], atol=1e-12)
        assert not a.stale and a.formation and a.d_sep == 0.55


def test_stale_plan_falls_back_to_last_known_state_with_wider_margin():
    plan = moving_plan(t0=5.0)
    a = align_neighbour(NeighbourInput(1, plan, d_ref=1.5, last_pos=np.array([9.0, 9.0, 2.0])), 5.31, **KW)
    assert a.stale and not a.formation
    assert a.d_sep == 0.5 + 0.05 + 0.3
    np.testing.assert_allclose(a.pos, np.tile([9.0, 9.0, 2.0], (9, 1)))
    # without a last state, the plan's position at t is held
    b = align_neighbour(NeighbourInput(1, plan, d_ref=1.5), 5.5, **KW)
    np.testing.assert_allclose(b.pos, np.tile(plan.sample(np.array([5.5]))[0], (9, 1)))


def test_nan_plan_is_rejected_and_unknown_neighbour_is_skipped():
    bad = Trajectory4D.from_grid(0.0, 0.05, np.full((5, 3), np.nan))
    a = align_neighbour(NeighbourInput(1, bad, last_pos=np.zeros(3)), 0.0, **KW)
    assert a.rejected and a.stale
    assert align_neighbour(NeighbourInput(2, None), 0.0, **KW) is None
    assert align_neighbour(NeighbourInput(2, bad), 0.0, **KW) is None


def test_select_slots_keeps_the_closest():
    far = align_neighbour(NeighbourInput(1, None, last_pos=np.array([10.0, 0, 0])), 0.0, **KW)
    near = align_neighbour(NeighbourInput(2, None, last_pos=np.array([1.0, 0, 0])), 0.0, **KW)
    assert [a.uav for a in select_slots([far, near], np.zeros(3), 1)] == [2]
