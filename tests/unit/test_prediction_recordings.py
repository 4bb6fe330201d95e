"""``swarmrt eval prediction --recordings``: folders of recordings written here, the whole-file split."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarmrt.cli import main
from swarmrt.predictor.recordings import file_split, folder_files, recording_windows, select, session


def _flight(path, rate: float, seconds: float, speed: float, still: bool = False) -> None:
    """One track CSV: a straight climb at ``speed`` m/s sampled at ``rate`` Hz (or a still hover)."""
    t = np.arange(0, seconds, 1.0 / rate)
    v = 0.0 if still else speed
    lines = ["t,id,x,y,z"] + [f"{ti:.4f},1,{v * ti:.5f},0.5,{1 + 0.5 * v * ti:.5f}" for ti in t]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture
def folders(tmp_path):
    a = tmp_path / "slow_lab"
    a.mkdir()
    for day in ("20240101", "20240102", "20240103", "20240104"):
        for k in range(2):
            _flight(a / f"{day}_1{k}_00_00.csv", 50.0, 4.0, 0.3, still=k == 1)
    (a / "files.csv").write_text("file,duration\nx.csv,3\n")  # an index: not a recording
    (a / "README.md").write_text("notes\n")
    b = tmp_path / "fast"
    b.mkdir()
    _flight(b / "run_a.csv", 10.0, 3.0, 5.0)
    _flight(b / "run_b.csv", 10.0, 1.0, 5.0)  # 10 frames: too short for one window
    return a, b


def test_split_by_session_never_mixes_a_day(folders):
    a, b = folders
    files = folder_files([a, b])
    assert set(files) == {"slow_lab", "fast"} and len(files["slow_lab"]) == 9  # README.md left out
    split = file_split(files["slow_lab"])
    by_day: dict = {}
    for f, s in split.items():
        by_day.setdefault(session(f), set()).add(s)
    assert all(len(s) == 1 for s in by_day.values())
    assert {s for v in by_day.values() for s in v} == {"train", "val", "test"}
    assert set(file_split(files["fast"]).values()) == {"test"}  # < 3 sessions: all held out
    assert session(a / "indoor_forward_3_davis_with_gt.txt") == session(
        a / "indoor_forward_3_snapdragon_x.txt"
    )
    assert sorted(select(files["slow_lab"], "all")) == files["slow_lab"]
    with pytest.raises(ValueError, match="split"):
        select(files["slow_lab"], "bogus")


def test_windows_are_10hz_and_skip_non_recordings(folders):
    a, b = folders
    w, info = recording_windows([a, b / "run_a.csv", b / "run_b.csv"])
    assert set(w) == {"slow_lab", "fast"}
    assert w["slow_lab"].rate_hz == 10.0 and w["slow_lab"].obs == 8 and w["slow_lab"].pred == 12
    assert len(w["slow_lab"]) == 8 * (40 - 20 + 1)  # 4 s at 10 Hz = 40 frames per file, stride 1
    assert len(w["fast"]) == 30 - 20 + 1 and info["fast"]["files"] == ["run_a.csv", "run_b.csv"]
    assert list(info["slow_lab"]["skipped"]) == ["files.csv"]
    still = w["slow_lab"].future.std(axis=2).max(axis=-1)[:, 0] == 0
    assert still.sum() == 4 * (40 - 20 + 1)


def test_eval_recordings_json_has_one_key_per_folder_with_cv_and_cp(folders, tmp_path, capsys):
    a, b = folders
    js = tmp_path / "r.json"
    assert (
        main(["eval", "prediction", "--recordings", str(a), str(b), "--classical-only", "--json", str(js)])
        == 0
    )
    out = json.loads(js.read_text())
    table = out["datasets"]
    assert set(table) == {"slow_lab", "fast", "slow_lab/moving", "fast/moving"}
    assert table["slow_lab/moving"][0]["windows"] == 4 * 21  # the 4 still files hold no moving window
    for rows in table.values():
        names = [r["method"] for r in rows]
        assert names[:2] == ["cv", "cp"] and "ukf" in names
        assert all(r["protocol"] == "deterministic" and r["ade_m"] >= 0 for r in rows)
        assert {"method", "ade_m", "fde_m", "protocol"} <= set(rows[0])
    cv = {k: next(r for r in rows if r["method"] == "cv") for k, rows in table.items()}
    cp = {k: next(r for r in rows if r["method"] == "cp") for k, rows in table.items()}
    assert cv["fast"]["ade_m"] < 1e-9 and cp["fast"]["ade_m"] > 1.0  # straight line: cv exact, cp not
    assert "non-numeric value at line 2" in out["recordings"]["slow_lab"]["skipped"]["files.csv"]
    assert "skipped files.csv" in capsys.readouterr().err
    js2 = tmp_path / "t.json"
    assert (
        main(
            [
                "eval",
                "prediction",
                "--recordings",
                str(a),
                "--split",
                "test",
                "--classical-only",
                "--json",
                str(js2),
            ]
        )
        == 0
    )
    test = json.loads(js2.read_text())
    n_test = sum(
        s == "test" for f, s in file_split(folder_files([a])["slow_lab"]).items() if f.name != "files.csv"
    )
    assert test["datasets"]["slow_lab"][0]["windows"] == n_test * 21
    assert main(["eval", "prediction", "--recordings", str(tmp_path / "nope")]) == 2


def test_slow_and_vertical_augmentation():
    pytest.importorskip("torch")
    from swarmrt.predictor.model import PredictorConfig
    from swarmrt.predictor.train import augment

    rng = np.random.default_rng(0)
    past = np.cumsum(rng.normal(size=(400, 2, 8, 3)), axis=2)
    future = past[:, :, -1:] + np.cumsum(rng.normal(size=(400, 2, 12, 3)), axis=2)
    off = dict(aug_rotate=False, aug_flip=False)
    p, f = augment(past, future, PredictorConfig(**off, aug_vertical=1.0), rng)
    np.testing.assert_array_equal(p, past[..., [2, 1, 0]])
    np.testing.assert_array_equal(f, future[..., [2, 1, 0]])
    p, f = augment(past, future, PredictorConfig(**off, aug_slow=0.5), rng)
    np.testing.assert_allclose(p[:, :, -1], past[:, :, -1])  # scaled about the last observed point
    k = np.linalg.norm(f[:, 0, -1] - p[:, 0, -1], axis=-1) / np.linalg.norm(
        future[:, 0, -1] - past[:, 0, -1], axis=-1
    )
    assert np.all(k <= 1 + 1e-9) and 0.35 < np.mean(k < 1 - 1e-9) < 0.65 and k.min() < 0.05


def test_eval_recordings_scores_a_gated_checkpoint(folders, tmp_path):
    pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint
    from swarmrt.predictor.gate import FEATURES, save_gated
    from swarmrt.predictor.model import LearnedPredictor, PredictorConfig, save_checkpoint

    cfg = PredictorConfig(width=8, key_width=8, epochs=1)
    save_checkpoint(tmp_path / "b.pt", LearnedPredictor(cfg, rate_hz=10.0), cfg)
    shut = {"features": list(FEATURES), "mean": [0.0] * 7, "std": [1.0] * 7, "coef": [0.0] * 7, "bias": -50.0}
    save_gated(tmp_path / "g.pt", load_checkpoint(tmp_path / "b.pt", "predictor"), shut)  # w = 0: exactly cv
    js = tmp_path / "g.json"
    args = ["eval", "prediction", "--recordings", str(folders[1]), "--json", str(js), "--threads", "1"]
    assert (
        main([*args, "--ckpt", f"ours={tmp_path / 'b.pt'}", "--ckpt", f"ours-gated={tmp_path / 'g.pt'}"]) == 0
    )
    rows = {r["method"]: r for r in json.loads(js.read_text())["datasets"]["fast"]}
    assert list(rows)[-2:] == ["ours", "ours-gated"]
    assert rows["ours-gated"]["ade_m"] == pytest.approx(rows["cv"]["ade_m"], abs=1e-9)
    assert rows["ours"]["ade_m"] > rows["cv"]["ade_m"] + 1e-3  # the untrained net is not cv
