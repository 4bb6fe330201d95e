"""Paired statistics of ``swarmrt eval control|formation`` (:mod:`swarmrt.evaluation.paired`)."""

import numpy as np
import pytest

from swarmrt.evaluation.paired import (
    bootstrap_ci,
    horizon_force_err,
    paired_diff,
    paired_vs,
    pairing_key,
    pass_mask,
    separation_violations,
)


def test_bootstrap_ci_covers_the_true_mean_about_95_percent():
    rng = np.random.default_rng(123)
    reps, n, mu = 300, 25, 1.5
    hits = 0
    for r in range(reps):
        lo, hi = bootstrap_ci(rng.normal(mu, 2.0, n), n_boot=2000, seed=r)
        hits += lo <= mu <= hi
    # the percentile bootstrap under-covers a little at n = 25 (about 93 %); 300 reps: SE 1.3 %
    assert 0.89 <= hits / reps <= 0.98


def test_bootstrap_ci_is_seeded_narrows_with_n_and_brackets_the_mean():
    x = np.random.default_rng(0).normal(0.3, 1.0, 10)
    assert bootstrap_ci(x) == bootstrap_ci(x)
    lo, hi = bootstrap_ci(x)
    assert lo < x.mean() < hi
    big = np.random.default_rng(1).normal(0.3, 1.0, 400)
    blo, bhi = bootstrap_ci(big)
    assert bhi - blo < 0.5 * (hi - lo)
    assert blo > 0  # a 0.3 shift over 400 samples (SE 0.05) excludes 0
    with pytest.raises(ValueError):
        bootstrap_ci([])


def test_paired_diff_sign_wins_and_trials():
    d = paired_diff([1.0, 2.0, 3.0, 0.5], [2.0, 2.0, 1.0, 1.5])  # a - b = -1, 0, 2, -1
    assert d["mean_diff"] == pytest.approx(0.0)
    assert d["wins"] == 2  # strictly lower only: the tie does not count
    assert d["trials"] == 4
    lo, hi = d["ci95"]
    assert -1.0 <= lo <= 0.0 <= hi <= 2.0
    better = paired_diff([1.0, 1.1, 0.9, 1.0], [2.0, 2.2, 1.8, 2.1])
    assert better["mean_diff"] < 0 and better["wins"] == 4 and better["ci95"][1] < 0


def _trial(method, seed, err, key="k"):
    return {"method": method, "scenario": "S", "seed": seed, "err": err, "pairing_key": key}


def test_paired_vs_pairs_by_seed_and_refuses_unpaired_trials():
    trials = [_trial("a", s, 1.0 + s) for s in (2, 0, 1)] + [_trial("b", s, 2.0 + 2 * s) for s in (1, 0, 3)]
    out = paired_vs(trials, {"scenario": "S"}, "a", "err")
    # seeds 0 and 1 only (2 and 3 flown by one method): a - b = -1, -2
    assert out == {"b": {**out["b"], "mean_diff": -1.5, "wins": 2, "trials": 2}}
    back = paired_vs(trials, {"scenario": "S"}, "b", "err")["a"]
    assert back["mean_diff"] == 1.5 and back["wins"] == 0
    trials.append(_trial("a", 3, None))  # a metric that is None (e.g. no passes) is left out
    assert paired_vs(trials, {"scenario": "S"}, "a", "err")["b"]["trials"] == 2
    trials[0]["pairing_key"] = "other"  # seed 2 is unpaired: it does not matter
    trials[1]["pairing_key"] = "other"  # seed 0 is paired: a different config must be refused
    with pytest.raises(ValueError, match="same config"):
        paired_vs(trials, {"scenario": "S"}, "a", "err")


def test_pairing_key_ignores_only_the_residual_model():
    tree = {"seed": 1000, "agent": {"residual": "hold"}, "sim": {"disturbances": {"preset": "regime2"}}}
    other = {"seed": 1000, "agent": {"residual": "diffusion", "residual_ckpt": "/x.pt"},
             "sim": {"disturbances": {"preset": "regime2"}}}  # fmt: skip
    assert pairing_key(tree) == pairing_key(other)
    assert pairing_key(tree) != pairing_key({**tree, "seed": 1001})
    assert tree["agent"] == {"residual": "hold"}  # not modified


def test_separation_violations_on_a_synthetic_record():
    d = np.array([1.0, 0.2, 0.2, 1.0, 0.1, 1.0, 0.25])  # distance of UAVs 0-1 per tick
    pos = np.zeros((7, 3, 3))
    pos[:, 1, 0] = d
    pos[:, 2, 1] = 5.0  # UAV 2 far from both
    assert separation_violations(pos, 0.3) == {"ticks": 4, "events": 3}
    assert separation_violations(pos, 0.15) == {"ticks": 1, "events": 1}
    pos[0, 2] = pos[0, 0] + [0.0, 0.0, 0.1]  # pair 0-2 violates at tick 0: counted, an event from the start
    assert separation_violations(pos, 0.3) == {"ticks": 5, "events": 4}


def test_pass_mask_marks_the_uav_below_within_the_radius():
    K = 5
    ref = np.zeros((K, 3, 3))
    ref[:, 0] = [0.0, 0.0, 2.5]  # upper UAV, fixed
    ref[:, 1, 0] = [-2.0, -0.6, 0.0, 0.6, 2.0]  # lower UAV crosses under it in x
    ref[:, 1, 2] = 2.0
    ref[:, 2] = [0.0, 5.0, 2.5]  # same height as UAV 0, far away
    m = pass_mask(ref, 0.75)
    assert m[:, 1].tolist() == [False, True, True, True, False]
    assert not m[:, 0].any() and not m[:, 2].any()  # nobody above them


def test_horizon_force_err_scores_every_row():
    rng = np.random.default_rng(0)
    K, M, T = 30, 2, 4
    res = rng.normal(size=(K, M, 3))
    fc = np.zeros((K, M, T, 3))
    for j in range(T):
        fc[: K - j, :, j] = res[j:]
    assert horizon_force_err(fc, res, 2) == pytest.approx(0.0)
    fc[:, :, 3] += [0.0, 0.0, 2.0]  # the last row is 2 N off everywhere
    n3, n = (K - 2 - 3) * M, sum((K - 2 - j) * M for j in range(T))
    assert horizon_force_err(fc, res, 2) == pytest.approx(np.sqrt(4.0 * n3 / n))


def _row(scenario, method, z=None, viol=None, track=1.0, paired=None):
    def ms(x):
        return None if x is None else {"mean": x, "std": 0.0, "n": 3}

    return {"scenario": scenario, "method": method, "z_pass_err_m": ms(z), "separation_violations": ms(viol),
            "tracking_err_m": ms(track), "paired_vs_by_metric": paired or {}}  # fmt: skip


def test_targets_pick_the_best_observer_and_judge_each_goal():
    from swarmrt.evaluation.paired import targets

    good = {"mean_diff": -0.03, "ci95": [-0.04, -0.02], "wins": 3, "trials": 3}
    weak = {"mean_diff": -0.01, "ci95": [-0.03, 0.01], "wins": 2, "trials": 3}
    rows = [
        _row("downwash-cross", "hold", z=0.10),
        _row("downwash-cross", "dob", z=0.08),  # the best observer
        _row("downwash-cross", "gpt", z=0.06),
        _row(
            "downwash-cross", "dm", z=0.05, paired={"z_pass_err_m": {"hold": good, "dob": good, "gpt": weak}}
        ),  # fmt: skip
        _row("stack-tight", "dnn", viol=10.0, track=1.0),
        _row("stack-tight", "hold", viol=4.0, track=1.0),
        _row(
            "stack-tight",
            "dm",
            viol=3.0,
            track=1.04,
            paired={"separation_violations": {"dnn": good, "hold": weak}},
        ),  # fmt: skip
    ]
    t = targets(rows)
    obs, gpt = t["downwash-cross"]
    assert obs["vs"] == "dob" and obs["reduction"] == pytest.approx(0.375) and obs["met_all"]
    assert gpt["vs"] == "gpt" and gpt["reduction"] == pytest.approx(1 / 6) and gpt["met"]
    st = {x["vs"]: x for x in t["stack-tight"]}
    assert st["dnn"]["met"] and st["dnn"]["tracking_worse"] == pytest.approx(0.04)
    assert not st["hold"]["met"]  # 25 % fewer only
    rows[-1]["tracking_err_m"]["mean"] = 1.06  # 6 % worse tracking: the dnn goal is missed too
    assert not {x["vs"]: x for x in targets(rows)["stack-tight"]}["dnn"]["met"]
    rows[4]["separation_violations"]["mean"] = 0.0  # no violations to cut: undecidable, not met or missed
    assert {x["vs"]: x for x in targets(rows)["stack-tight"]}["dnn"]["met"] is None
    rows[3]["paired_vs_by_metric"]["z_pass_err_m"]["dob"] = weak  # CI includes 0: not all met
    assert not targets(rows)["downwash-cross"][0]["met_all"]


def test_complete_seeds_keeps_the_seeds_every_method_flew():
    from swarmrt.evaluation.paired_merge import complete_seeds

    t = [{"scenario": "S", "regime": "r", "method": m, "seed": s} for m, s in
         [("a", 0), ("b", 0), ("a", 1), ("b", 1), ("a", 2)]]  # fmt: skip
    t.append({"scenario": "T", "regime": "r", "method": "a", "seed": 2})  # another cell, one method
    kept = complete_seeds(t)
    assert sorted((x["scenario"], x["method"], x["seed"]) for x in kept) == [
        ("S", "a", 0),
        ("S", "a", 1),
        ("S", "b", 0),
        ("S", "b", 1),
        ("T", "a", 2),
    ]
