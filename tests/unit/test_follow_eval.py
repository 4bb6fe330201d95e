"""``swarmrt eval follow``'s JSON contract, and the replayed real flights it uses as leaders."""

import json

import numpy as np
import pytest

from swarmrt.scenarios import leader as leader_mod
from swarmrt.scenarios import make_scenario

HAVE_REAL = (leader_mod.real_data_dir() / leader_mod.REPLAYS["uzh-fpv-5"].path).is_file()


def test_eval_follow_quick_writes_the_json_contract(tmp_path):
    pytest.importorskip("torch")
    from swarmrt.cli import main

    out = tmp_path / "follow.json"
    leaders = "wander,replay:uzh-fpv-5" if HAVE_REAL else "wander"
    argv = ["eval", "follow", "--quick", "--leaders", leaders, "--references", "cv,ours", "--duration", "3",
            "--jobs", "1", "--json", str(out), "--html", str(tmp_path / "follow.html")]  # fmt: skip
    assert main(argv) == 0
    data = json.loads(out.read_text())
    rows = data["rows"]
    assert [(r["leader"], r["reference"]) for r in rows] == [
        (ld, r) for ld in leaders.split(",") for r in ("cv", "ours")
    ]
    for r in rows:
        assert r["trials"] == 2
        for key in ("tracking_err_m", "formation_rmse_m"):
            assert set(r[key]) >= {"mean", "std"} and 0.0 < r[key]["mean"] < 1.0
    assert len(data["runs"]) == 2 * len(rows)
    t = {x["leader"]: x for x in data["targets"]}
    for ld in leaders.split(","):
        by = {r["reference"]: r["tracking_err_m"]["mean"] for r in rows if r["leader"] == ld}
        assert t[ld]["reduction"] == pytest.approx(1 - by["ours"] / by["cv"])
        assert t[ld]["met"] == (t[ld]["reduction"] >= 0.2)
    assert (tmp_path / "follow.html").is_file() and (tmp_path / "follow.png").is_file()
    merged = tmp_path / "merged.json"
    assert main(["eval", "follow", "--merge", str(out), "--json", str(merged)]) == 0
    assert json.loads(merged.read_text())["rows"] == rows


def test_unknown_leader_or_reference_is_named():
    from swarmrt.cli import main

    with pytest.raises(SystemExit, match="unknown leader 'replay:nope'"):
        main(["eval", "follow", "--leaders", "replay:nope", "--references", "cv"])
    with pytest.raises(SystemExit, match="--references: unknown 'kf'"):
        main(["eval", "follow", "--references", "kf"])


@pytest.mark.skipif(not HAVE_REAL, reason="../shared/data/real is absent")
def test_a_replay_starts_at_the_origin_above_its_altitude_and_is_smooth():
    sc = make_scenario("triangle-replay", recording=0, altitude=2.0)
    c = sc.reference.centre
    assert sc.duration == pytest.approx(c.duration) and c.duration > 15.0
    t = np.arange(0.0, c.duration, 0.01)
    p, v, a = c(t)
    np.testing.assert_allclose(p[0, :2], 0.0, atol=1e-12)
    assert p[:, 2].min() >= 2.0 - 1e-9 and p[:, 2].min() < 2.01
    np.testing.assert_allclose(np.gradient(p, t, axis=0)[1:-1], v[1:-1], atol=0.02)  # v is p's derivative
    assert np.all(np.isfinite(a))
    q, _, _ = make_scenario("triangle-replay", recording=0, altitude=2.0, yaw_deg=90.0).reference.centre(t)
    np.testing.assert_allclose(q[:, 0], -p[:, 1], atol=1e-9)  # rotated about z
    np.testing.assert_allclose(q[:, 1], p[:, 0], atol=1e-9)
    pe, ve, _ = c(np.array([c.duration + 5.0]))
    np.testing.assert_allclose(pe[0], p[-1], atol=0.1)
    assert np.all(ve == 0.0)  # held still after the end


def test_a_missing_recording_names_the_folder(tmp_path, monkeypatch):
    monkeypatch.setenv("SWARMRT_REAL_DATA", str(tmp_path))
    leader_mod._track.cache_clear()
    try:
        with pytest.raises(ValueError, match="SWARMRT_REAL_DATA"):
            make_scenario("triangle-replay", recording=1)
    finally:
        leader_mod._track.cache_clear()
