import numpy as np

from swarmrt.neighbours import NeighbourInput, align_neighbour, align_neighbours, needs_forecast, select_slots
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


def test_late_plan_is_used_for_the_part_it_covers_with_wider_margin():
    plan = moving_plan(t0=5.0)  # samples at 5.0 .. 5.8 s
    for t in (5.31, 5.5, 5.8):
        a = align_neighbour(NeighbourInput(1, plan, d_ref=1.5, last_pos=np.array([9.0, 9.0, 2.0])), t, **KW)
        assert a.source == "late" and a.stale and not a.formation
        assert a.d_sep == 0.5 + 0.05 + 0.3
        grid = t + 0.05 * np.arange(9)
        np.testing.assert_allclose(a.pos, plan.sample(grid), atol=1e-12)  # the plan, then CV from its end
        np.testing.assert_allclose(a.pos[:, 0], 1.0 + 2.0 * (grid - 5.0), atol=1e-12)
    assert needs_forecast(plan, 5.8, 0.3) is False and needs_forecast(plan, 5.81, 0.3) is True


def test_stale_plan_falls_back_to_last_known_state_with_wider_margin():
    plan = moving_plan(t0=5.0)
    a = align_neighbour(NeighbourInput(1, plan, d_ref=1.5, last_pos=np.array([9.0, 9.0, 2.0])), 5.81, **KW)
    assert a.stale and not a.formation and a.source == "last"
    assert a.d_sep == 0.5 + 0.05 + 0.3
    np.testing.assert_allclose(a.pos, np.tile([9.0, 9.0, 2.0], (9, 1)))
    # without a last state, the plan's first sample (where the neighbour was when it made it) is held
    b = align_neighbour(NeighbourInput(1, plan, d_ref=1.5), 6.0, **KW)
    np.testing.assert_allclose(b.pos, np.tile(plan.pos[0], (9, 1)))


def test_assumed_trajectory_only_for_a_neighbour_never_heard_from():
    slot = Trajectory4D.from_grid(0.0, 0.05, np.tile([1.2, 0.0, 2.0], (9, 1)))
    a = align_neighbour(NeighbourInput(1, None, d_ref=1.2, assumed=slot), 0.0, **KW)
    assert a.source == "assumed" and a.stale and not a.formation and a.d_sep == 0.5 + 0.05 + 0.3
    np.testing.assert_allclose(a.pos, slot.pos)
    b = align_neighbour(NeighbourInput(1, moving_plan(0.0), d_ref=1.2, assumed=slot), 0.0, **KW)
    assert b.source == "plan" and b.formation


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


def test_the_vectorised_path_matches_the_one_by_one_path():
    """align_neighbours (fresh and late plans in one batch) against align_neighbour, one neighbour at a time,
    for fresh, late, expired, NaN, generic (non-uniform), single-sample and never-heard neighbours."""
    rng = np.random.default_rng(0)
    uniform = [
        Trajectory4D.uniform(t0, 0.05, rng.normal(size=(17, 3)), rng.normal(size=(17, 3)))
        for t0 in (5.0, 4.8, 4.6, 4.3, 4.0)
    ]
    generic = Trajectory4D(np.array([4.9, 5.0, 5.3]), rng.normal(size=(3, 3)))
    single = Trajectory4D.uniform(4.9, 0.05, rng.normal(size=(1, 3)))
    bad = Trajectory4D.uniform(5.0, 0.05, np.full((17, 3), np.nan))
    slot = Trajectory4D.from_grid(5.1, 0.05, rng.normal(size=(9, 3)))
    fc = Trajectory4D.from_grid(4.9, 0.1, rng.normal(size=(13, 3)))
    nbs = [NeighbourInput(n, p, d_ref=1.5 if n % 2 else None) for n, p in enumerate(uniform)]
    nbs += [
        NeighbourInput(10, generic, d_ref=1.5),
        NeighbourInput(11, single, d_ref=1.5),
        NeighbourInput(12, bad, d_ref=1.5, last_pos=np.zeros(3)),
        NeighbourInput(13, None, d_ref=1.5, assumed=slot),
        NeighbourInput(14, uniform[4], d_ref=1.5, forecast=fc, forecast_until=5.5),
        NeighbourInput(15, None),
    ]
    seen = set()
    for t in (5.1, 5.2, 5.35, 5.6, 5.85):
        grid = t + 0.05 * np.arange(9)
        batch = align_neighbours(nbs, t, grid, 0.5, 0.05, 0.3, 0.3)
        one = [align_neighbour(nb, t, 0.05, 8, 0.5, 0.05, 0.3, 0.3) for nb in nbs]
        one = [a for a in one if a is not None]
        assert [a.uav for a in batch] == [a.uav for a in one]
        seen |= {a.source for a in one}
        for x, y in zip(batch, one, strict=True):
            assert (x.source, x.stale, x.formation, x.d_sep, x.d_ref, x.rejected) == (
                y.source, y.stale, y.formation, y.d_sep, y.d_ref, y.rejected
            )  # fmt: skip
            np.testing.assert_allclose(x.pos, y.pos, rtol=0, atol=1e-12)
    assert seen == {"plan", "late", "forecast", "last", "assumed"}
