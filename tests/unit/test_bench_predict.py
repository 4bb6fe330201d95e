import json

import pytest

from swarmrt.cli import main


def test_bench_predict_writes_every_method(tmp_path, capsys):
    pytest.importorskip("torch")
    js = tmp_path / "p.json"
    assert (
        main(["bench", "predict", "--agents", "5", "--repeats", "3", "--threads", "1", "--json", str(js)])
        == 0
    )
    out = json.loads(js.read_text())
    names = [m["method"] for m in out["methods"]]
    assert out["agents"] == 5 and {"cv", "kf", "ukf", "ours", "lbebm-coupled", "lstm", "tcn"} <= set(names)
    for m in out["methods"]:
        assert m["latency_ms"]["median"] > 0 and m["latency_ms"]["p90"] >= m["latency_ms"]["median"]
    assert "threads" in out and "threads" in capsys.readouterr().out
