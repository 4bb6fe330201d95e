"""``swarmrt train predictor --eth-ucy`` + ``swarmrt eval prediction --real --eth-ckpt-dir`` on a synthetic
ETH/UCY-layout folder (no real data needed), and the best-of-S rows of a multimodal checkpoint."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarmrt.cli import main

torch = pytest.importorskip("torch")


def _write_scene_file(path, seed, frames=60, agents=4):
    """``frame  agent  x  y`` rows, frame step 10 (2.5 Hz), straight walks with small turns."""
    rng = np.random.default_rng(seed)
    rows = []
    for a in range(agents):
        p = rng.uniform(-5, 5, 2)
        v = rng.uniform(-1, 1, 2)
        for k in range(frames):
            v = v + rng.normal(0, 0.02, 2)
            p = p + 0.4 * v
            rows.append(f"{10 * k}\t{a + 1}\t{p[0]:.3f}\t{p[1]:.3f}")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(rows) + "\n")


@pytest.fixture(scope="module")
def fake_real(tmp_path_factory):
    root = tmp_path_factory.mktemp("real")
    for i, split in enumerate(("train", "val", "test")):
        _write_scene_file(root / "eth_ucy" / "hotel" / split / f"x_{split}.txt", seed=i)
    return root


def test_eth_ucy_per_scene_training_and_eval(fake_real, tmp_path):
    ck = tmp_path / "ck"
    ck.mkdir()
    for model, name in (("decoupled", "ours"), ("cvae", "cvae")):
        rc = main(
            ["train", "predictor", "--eth-ucy", str(fake_real / "eth_ucy"), "--scene", "hotel"]
            + ["--model", model, "--epochs", "1", "--width", "16", "--threads", "1", "--quiet"]
            + ["--set", "samples=4", "--out", str(ck / f"{name}-hotel.pt")]
        )
        assert rc == 0
    assert torch.load(ck / "ours-hotel.pt", weights_only=True)["extra"]["rate_hz"] == pytest.approx(2.5)
    js = tmp_path / "t.json"
    rc = main(
        ["eval", "prediction", "--real", str(fake_real), "--eth-ckpt-dir", str(ck), "--samples", "4"]
        + ["--threads", "1", "--json", str(js)]
    )
    assert rc == 0
    table = json.loads(js.read_text())["datasets"]
    assert set(table) == {"eth_ucy/hotel", "eth_ucy/avg"}  # the shipped 10 Hz models do not apply at 2.5 Hz
    rows = {(r["method"], r["protocol"]): r for r in table["eth_ucy/hotel"]}
    assert {("cv", "deterministic"), ("ours", "deterministic"), ("cvae", "best-of-4")} <= set(rows)
    assert ("ours", "best-of-4") not in rows  # deterministic models get no best-of row
    assert rows[("cv", "deterministic")]["gflops"] is None and rows[("ours", "deterministic")]["gflops"] > 0
    avg = {(r["method"], r["protocol"]): r for r in table["eth_ucy/avg"]}
    assert avg[("ours", "deterministic")]["ade_m"] == pytest.approx(rows[("ours", "deterministic")]["ade_m"])


def test_train_cli_errors(fake_real, tmp_path, capsys):
    out = str(tmp_path / "x.pt")
    assert main(["train", "predictor", "--eth-ucy", str(fake_real / "eth_ucy"), "--out", out]) == 2
    assert "--scene" in capsys.readouterr().err
    cfg = tmp_path / "c.yaml"
    cfg.write_text("model: decoupled\nwidht: 3\n")
    with pytest.raises(SystemExit):
        main(["train", "predictor", "--scene", "hotel", "--out", out])  # needs --data or --eth-ucy
    rc = main(["train", "predictor", "--data", str(tmp_path), "--config", str(cfg), "--out", out])
    assert rc == 2 and "widht" in capsys.readouterr().err
