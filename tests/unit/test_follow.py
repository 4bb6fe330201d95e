"""Following a leader on a reference built from its predicted key points (``agent.reference: predicted``)."""

import numpy as np
import pytest

from agents.drone import DroneAgent
from swarmrt.config import ConfigError, RunConfig, load_config
from swarmrt.predictor.keypoints import KP_STEPS, keypoints_to_reference, keypoints_to_state_reference
from swarmrt.predictor.neighbour import LeaderReference


def _wander(extra=(), dur=4.0):
    return load_config(None, [f"duration_s={dur}", "scenario.name=triangle-wander", f"scenario.params.duration={dur}",
                              *extra])  # fmt: skip


def test_state_reference_velocity_is_the_derivative_of_the_position():
    rng = np.random.default_rng(0)
    kp, p_last = rng.normal(size=(2, 4, 3)), rng.normal(size=(2, 3))
    tq = np.linspace(9.8, 11.6, 400)  # before the first knot, between, after the last
    x = keypoints_to_state_reference(kp, 10.0, 0.1, tq, p_last)
    np.testing.assert_array_equal(x[..., :3], keypoints_to_reference(kp, 10.0, 0.1, tq, p_last))
    eps = 1e-6
    fd = (
        keypoints_to_reference(kp, 10.0, 0.1, tq + eps, p_last)
        - keypoints_to_reference(kp, 10.0, 0.1, tq - eps, p_last)
    ) / (2 * eps)
    inside = (tq > 10.0 + eps) & (tq < 11.2 - eps)
    np.testing.assert_allclose(x[:, inside, 3:], fd[:, inside], atol=1e-5)
    assert np.all(x[:, tq < 10.0, 3:] == 0.0)  # the first knot is held before it
    slope = (kp[:, 3] - kp[:, 2]) / 0.3
    np.testing.assert_allclose(
        x[:, tq > 11.2 + 1e-9, 3:], np.broadcast_to(slope[:, None], x[:, tq > 11.2 + 1e-9, 3:].shape)
    )


def _feed(agent, lead, t, p):
    """Put a leader track t (H,), p (H, 3) into the follower's inbox history, as released plans do."""
    agent.inbox.history[lead].extend(zip(t.tolist(), p.tolist(), strict=True))


def test_a_follower_flies_the_pchip_of_the_predicted_key_points_offset_by_its_slot():
    cfg = _wander(["agent.reference=predicted", "agent.reference_predictor=cv"])
    agent = DroneAgent(1, cfg)
    t = 5.0 + 0.05 * np.arange(20)  # 0.95 s of history at 20 Hz
    v = np.array([2.0, -1.0, 0.3])
    p = np.array([1.0, 2.0, 3.0]) + np.outer(t - t[0], v)
    _feed(agent, 0, t, p)
    tq = t[-1] + 0.05 + agent.ctrl.grid
    x = agent._follow_reference(tq)
    off = agent.scenario.reference.offsets
    kp = (p[-1] + np.outer(np.asarray(KP_STEPS) / 10.0, v))[None]  # cv on a line is exact
    want = keypoints_to_state_reference(kp, t[-1], 0.1, tq, p[-1:])[0]
    want[:, :3] += off[1] - off[0]
    np.testing.assert_allclose(x, want, atol=1e-9)
    np.testing.assert_allclose(x[:, 3:], np.broadcast_to(v, (tq.size, 3)), atol=1e-9)  # a line stays one
    assert agent.follow.fallbacks == 0


def test_the_oracle_takes_its_key_points_from_the_leaders_true_path():
    cfg = _wander(["agent.reference=predicted", "agent.reference_predictor=oracle"])
    agent = DroneAgent(2, cfg)
    path = agent.scenario.reference
    t = 1.0 + 0.05 * np.arange(3)  # a short history is enough for the oracle
    _feed(agent, 0, t, path.ref(0, t)[:, :3])
    tq = t[-1] + agent.ctrl.grid
    kp = path.ref(0, t[-1] + np.asarray(KP_STEPS) / 10.0)[None, :, :3]
    want = keypoints_to_reference(kp, t[-1], 0.1, tq, path.ref(0, t[-1:])[:, :3])[0]
    np.testing.assert_allclose(
        agent.reference(t[-1])[:, :3], want + path.offsets[2] - path.offsets[0], atol=1e-12
    )
    assert not np.allclose(want, path.ref(0, tq)[:, :3], atol=1e-3)  # PCHIP of 4 points, not the path itself
    assert np.max(np.abs(want - path.ref(0, tq)[:, :3])) < 0.05


def test_reference_scenario_is_the_scenarios_and_the_leader_keeps_its_own():
    for extra in ([], ["agent.reference=predicted"]):
        cfg = _wander(extra)
        agent = DroneAgent(0, cfg)  # the default, and the leader itself
        assert agent.follow is None
        for t in (0.0, 1.3, 3.05):
            np.testing.assert_array_equal(
                agent.reference(t), agent.scenario.reference.ref(0, t + agent.ctrl.grid)
            )
    assert DroneAgent(1, _wander()).follow is None


def test_followers_never_see_the_leaders_plan_and_the_leader_no_formation_term():
    from swarmrt.run.inprocess import run_inprocess

    rec = run_inprocess(_wander(["agent.reference=predicted", "agent.reference_predictor=cv"], dur=1.5))
    lead, fol = rec.agents[0], rec.agents[1]
    assert not any(n.formation for n in lead.last.result.neighbours)
    got = next(n for n in fol.last.result.neighbours if n.uav == 0)
    hist = fol.inbox.history[0]
    th, ph = np.array([h[0] for h in hist]), np.array([h[1] for h in hist])
    grid = rec.t[-1] + fol.ctrl.grid
    np.testing.assert_allclose(got.pos, fol.follow.state(th, ph, grid)[:, :3], atol=1e-9)
    plan = fol.inbox.plans[0].sample(grid)
    assert np.max(np.linalg.norm(got.pos - plan, axis=1)) > 1e-4  # the leader's real plan differs
    assert got.formation and not got.stale


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match="reference_predictor"):
        load_config(None, ["agent.reference_predictor=bogus"])
    with pytest.raises(ValueError, match="agent.leader"):
        DroneAgent(1, _wander(["agent.reference=predicted", "agent.leader=7"]))
    cfg = RunConfig.model_validate(
        {
            "scenario": {"name": "grid-hover", "params": {"n_uav": 10}},
            "agent": {"reference": "predicted", "max_neighbours": 2},
        }  # fmt: skip
    )
    with pytest.raises(ValueError, match="not among uav9's neighbours"):
        DroneAgent(9, cfg)
    with pytest.raises(ValueError, match="true path"):
        LeaderReference("oracle")


def test_oracle_reference_tracks_a_curving_leader_better_than_cv():
    from swarmrt.evaluation.follow import case, run_one

    err = {r: run_one(case("wander", r, 0, 5.0))["tracking_err_m"] for r in ("oracle", "cv")}
    assert err["oracle"] < 0.8 * err["cv"], err
