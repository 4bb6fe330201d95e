"""``swarmrt eval prediction`` on a tiny generated dataset (classical baselines and a tiny checkpoint)."""

from __future__ import annotations

import json

import pytest

from swarmrt.cli import main
from swarmrt.dataset import generate as gen


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    gen.generate(out, seed=1, scenarios=["U1-Dense"], jobs=1, max_frames=200)
    return out


def test_eval_prediction_writes_table_one(tiny, tmp_path, capsys):
    pytest.importorskip("torch")
    ckpt = tmp_path / "p.pt"
    assert (
        main(
            [
                "train",
                "predictor",
                "--data",
                str(tiny),
                "--out",
                str(ckpt),
                "--epochs",
                "1",
                "--width",
                "16",
                "--quiet",
            ]
        )
        == 0
    )
    js = tmp_path / "t1.json"
    assert main(["eval", "prediction", "--data", str(tiny), "--ckpt", f"ours={ckpt}", "--json", str(js)]) == 0
    table = json.loads(js.read_text())["datasets"]
    assert set(table) == {"swarmrt", "swarmrt/U1-Dense"}
    methods = [r["method"] for r in table["swarmrt"]]
    assert methods == ["cv", "kf", "kf-ca", "ukf", "ours"]
    for r in table["swarmrt"]:
        assert r["ade_m"] > 0 and r["fde_m"] >= r["ade_m"] and r["protocol"] == "deterministic"
        assert r["latency_ms"] > 0
    ours = table["swarmrt"][-1]
    assert ours["params_m"] > 0
    assert "U1-Dense" in capsys.readouterr().out


def test_eval_prediction_needs_a_dataset(capsys):
    assert main(["eval", "prediction"]) == 2
    assert "--data" in capsys.readouterr().err
