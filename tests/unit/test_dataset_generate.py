"""Dataset generation end to end on short flights: files, manifest, hashes, splits, determinism, atomicity."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarmrt.dataformat import MANIFEST, Dataset, DatasetError, split_blocks
from swarmrt.dataset import generate as gen
from swarmrt.dataset.importers import RecordingFormatError, load_swarmrt_dataset


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    out = tmp_path_factory.mktemp("ds")
    man = gen.generate(out, seed=3, scenarios=["U1-Dense", "L1-Indoor"], jobs=2, max_frames=60)
    return out, man


def test_files_manifest_and_contents(small):
    out, man = small
    ds = Dataset(out)
    assert ds.scenarios == ["U1-Dense", "L1-Indoor"] and man["frame_rate_hz"] == 10.0
    assert man["control_rate_hz"] == pytest.approx(20.0)
    f = ds.frames("U1-Dense")
    assert f.pos.shape == (60, 3, 3) and f.t.shape == (60,)
    np.testing.assert_allclose(np.diff(f.t), 0.1, atol=1e-9)
    assert set(np.unique(f.intention)) <= {0, 1, 2} and set(np.unique(f.sector)) <= set(range(1, 9))
    c = ds.control("U1-Dense")
    assert c.omega.shape == (119 * 3, 9) and c.u.shape == c.delta.shape == (357, 3)  # last tick left out
    # Delta is the true residual: m_bar a = u - Delta + m_bar g  (m_bar = 1 kg nominal)
    g = np.array([0.0, 0.0, -9.81])
    np.testing.assert_allclose(c.omega[:, 6:9], c.u - c.delta + g, atol=1e-6)


def test_splits_are_contiguous_time_blocks(small):
    f = Dataset(small[0]).frames("L1-Indoor")
    blocks = split_blocks(f.split)
    assert [b[0] for b in blocks] == ["train", "val", "test"]
    assert blocks[0][1] == 0 and blocks[-1][2] == 60
    assert (blocks[0][2] - blocks[0][1]) == 42  # 70 % of 60


def test_same_seed_same_content(small, tmp_path):
    man = gen.generate(tmp_path, seed=3, scenarios=["U1-Dense", "L1-Indoor"], jobs=1, max_frames=60)
    assert man["content_sha256"] == small[1]["content_sha256"]
    other = gen.generate(tmp_path / "b", seed=4, scenarios=["U1-Dense"], jobs=1, max_frames=60)
    assert (
        other["scenarios"]["U1-Dense"]["files"]["frames"]["sha256"]
        != small[1]["scenarios"]["U1-Dense"]["files"]["frames"]["sha256"]
    )


def test_tampered_or_incomplete_folders_are_refused(small, tmp_path):
    out, _ = small
    bad = tmp_path / "bad"
    bad.mkdir()
    for p in out.iterdir():
        (bad / p.name).write_bytes(p.read_bytes())
    frames = bad / "U1-Dense.frames.csv"
    frames.write_text(frames.read_text()[:-50])
    with pytest.raises(DatasetError, match="SHA-256"):
        Dataset(bad)
    (bad / MANIFEST).unlink()
    with pytest.raises(DatasetError, match="no manifest"):
        Dataset(bad)
    with pytest.raises(RecordingFormatError, match="no manifest"):
        load_swarmrt_dataset(bad, "U1-Dense")


def test_interrupted_generation_leaves_no_manifest(tmp_path, monkeypatch):
    def boom(*a, **k):
        raise RuntimeError("killed mid-run")

    monkeypatch.setattr(gen, "generate_scenario", boom)
    with pytest.raises(RuntimeError):
        gen.generate(tmp_path, scenarios=["U1-Dense"], jobs=1, max_frames=20)
    assert not (tmp_path / MANIFEST).exists()


def test_unknown_scenario_is_a_clear_error(tmp_path):
    with pytest.raises(ValueError, match="unknown scenario"):
        gen.generate(tmp_path, scenarios=["Z9-Nowhere"], max_frames=10)


def test_our_dataset_loads_as_a_recording(small):
    rec = load_swarmrt_dataset(small[0], "U1-Dense")
    assert sorted(rec.tracks) == ["uav0", "uav1", "uav2"] and rec.rate_hz == 10.0
    assert json.dumps(rec.meta["split"][:3]) == '["train", "train", "train"]'


def test_stats_and_plot_commands(small, tmp_path, capsys):
    from swarmrt.cli import main

    out, _ = small
    js = tmp_path / "stats.json"
    assert main(["dataset", "stats", str(out), "--json", str(js)]) == 0
    text = capsys.readouterr().out
    assert "U1-Dense" in text and "Turning intensity" in text and "paper" in text
    st = json.loads(js.read_text())["scenarios"]["U1-Dense"]
    assert st["frames"] == 60 and set(st["speed_mps"]) >= {"mean", "std"}
    png = tmp_path / "u1.png"
    assert main(["dataset", "plot", str(out), "--scenario", "U1-Dense", "--out", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert main(["dataset", "stats", str(tmp_path)]) == 2  # not a dataset: clear error, no traceback
    assert "no manifest" in capsys.readouterr().err
