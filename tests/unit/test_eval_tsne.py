"""``swarmrt eval tsne`` on a tiny generated dataset with the shipped checkpoints."""

import json

import numpy as np
import pytest

pytest.importorskip("torch")
pytest.importorskip("sklearn")

from swarmrt.cli import main  # noqa: E402
from swarmrt.dataset.generate import generate  # noqa: E402
from swarmrt.evaluation.tsne import energy_distance  # noqa: E402


def test_energy_distance_separates_distributions():
    rng = np.random.default_rng(0)
    a, b = rng.normal(0, 1, (300, 4)), rng.normal(0, 1, (300, 4))
    assert abs(energy_distance(a, b)) < 0.05
    assert energy_distance(a, b + 1.0) > 0.5
    assert energy_distance(a, 0.1 * b) > 0.2  # a collapsed spread is a different distribution


def test_eval_tsne_rows_and_embedding(tmp_path):
    generate(tmp_path / "ds", seed=5, scenarios=["L1-Indoor"], jobs=1, max_frames=200)
    out = tmp_path / "tsne.json"
    rc = main(["eval", "tsne", "--data", str(tmp_path / "ds"), "--methods", "hold,gp,dm", "--points", "60", "--seeds", "2",
               "--json", str(out)])  # fmt: skip
    assert rc == 0 and out.with_suffix(".png").is_file()
    res = json.loads(out.read_text())
    assert [r["method"] for r in res["rows"]] == ["hold", "gp", "dm", "dm-sample"]
    n = res["windows"]
    assert set(res["embedding"]) == {"true", "hold", "gp", "dm", "dm-sample"}
    assert all(np.asarray(v).shape == (n, 2) for v in res["embedding"].values())
    assert all(r["force_rmse_n"]["mean"] > 0 and r["energy_distance"]["n"] == 2 for r in res["rows"])
    assert all(r["energy_distance"]["mean"] > -1e-6 for r in res["rows"])
