"""swarmrt.checkpoint: every shipped checkpoint gives its stored forward pass, loads with weights_only=True,
and the loader names what is wrong (missing file, wrong kind, wrong version, not a checkpoint).

The stored values (``data/checkpoint_outputs.json``) were recorded from the checkpoints in their previous
formats, with the previous loaders, before they were converted; the converted files gave bit-identical
outputs. After retraining a shipped model, regenerate them with ``python tests/unit/test_checkpoints.py
--update`` and say so in the commit.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

PKG = Path(__file__).resolve().parents[2] / "swarmrt"
SHIPPED = sorted(PKG.glob("predictor/checkpoints/**/*.pt")) + sorted(PKG.glob("residual/checkpoints/*.pt"))
EXPECTED_FILE = Path(__file__).parent / "data" / "checkpoint_outputs.json"
RTOL = 1e-5
"""Relative to each output's largest magnitude. float32 kernels differ between CPUs: on an AMD EPYC the
cvae-hotel forward pass came out 7.9e-6 (relative to its largest value) off the stored one, past the earlier
1e-6; a changed weight, normaliser or input path moves them by far more."""


def rel(path: Path) -> str:
    return path.relative_to(PKG).as_posix()


def predictor_input(rate_hz: float | None) -> tuple[np.ndarray, np.ndarray]:
    """past (1, 3, 8, 3) [m]: two agents on seeded random walks at about 1 m/s, the third absent (NaN)."""
    rng = np.random.default_rng(0)
    step = 1.0 / (rate_hz or 10.0)
    past = np.cumsum(rng.normal(size=(1, 3, 8, 3)) * step, axis=2) + np.array([0.0, 0.0, 2.0])
    past[:, 2] = np.nan
    return past, np.array([[True, True, False]])


def residual_input(norm, history: int, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """hist (2, H, 15), plan (2, T, 6) drawn around the checkpoint's own normaliser (seed 0)."""
    rng = np.random.default_rng(0)
    hist = norm.hist_mean + norm.hist_std * rng.normal(size=(2, history, 15))
    plan = norm.plan_mean + norm.plan_std * rng.normal(size=(2, horizon, 6))
    return hist, plan


def forward(path: Path) -> dict[str, np.ndarray]:
    """One forward pass of a freshly loaded checkpoint: predictors' (and the refiner's) ``predict`` for the
    present agents (2, 12, 3) [m]; residual models' ``forecast`` mean, std (2, T, 3) [N]. Sampling models draw
    from generators seeded on load, so a first call is deterministic."""
    if path.parent.name == "checkpoints" and path.parent.parent.name == "residual":
        from swarmrt.residual import make_residual

        model = make_residual(path.stem, path)
        mean, std = model.forecast(*residual_input(model.normalizer, model.history, model.horizon))
        return {"mean": mean, "std": std}
    from swarmrt.predictor.methods import load_one

    model = load_one(path)
    past, mask = predictor_input(model.rate)
    return {"predict": model.predict(past, mask, model.rate or None)[mask]}


def expected() -> dict:
    return json.loads(EXPECTED_FILE.read_text())


def test_every_shipped_checkpoint_has_a_stored_forward_pass():
    assert len(SHIPPED) == 29 and set(expected()) == {rel(p) for p in SHIPPED}


@pytest.mark.parametrize("path", SHIPPED, ids=rel)
def test_shipped_forward_pass_matches_stored(path):
    pytest.importorskip("torch")
    want = expected()[rel(path)]
    got = forward(path)
    assert set(got) == set(want)
    for key, value in want.items():
        value = np.asarray(value)
        np.testing.assert_allclose(
            got[key], value, rtol=0.0, atol=RTOL * np.abs(value).max(), err_msg=f"{rel(path)} {key}"
        )


@pytest.mark.parametrize("path", SHIPPED, ids=rel)
def test_shipped_checkpoint_loads_with_weights_only(path):
    torch = pytest.importorskip("torch")
    from swarmrt.checkpoint import FORMAT_VERSION, check_checkpoint

    # the safe unpickler refuses anything but tensors and plain data
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    check_checkpoint(ckpt, None, str(path))
    assert ckpt["format_version"] == FORMAT_VERSION
    kind = "residual" if "residual" in path.parts else "refiner" if path.stem == "refiner" else "predictor"
    assert ckpt["kind"] == kind


def test_missing_file(tmp_path):
    pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint

    with pytest.raises(FileNotFoundError, match=r"predictor checkpoint not found: .*nope\.pt"):
        load_checkpoint(tmp_path / "nope.pt", "predictor")


def test_wrong_kind():
    pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint
    from swarmrt.predictor.model import load_checkpoint as load_predictor

    gp = PKG / "residual" / "checkpoints" / "gp.pt"
    with pytest.raises(
        ValueError, match="gp.pt holds a residual checkpoint, expected a predictor checkpoint"
    ):
        load_checkpoint(gp, "predictor")
    with pytest.raises(ValueError, match="holds a residual checkpoint, expected a predictor checkpoint"):
        load_predictor(gp)
    ours = PKG / "predictor" / "checkpoints" / "ours.pt"
    with pytest.raises(ValueError, match="holds a predictor checkpoint, expected a residual checkpoint"):
        load_checkpoint(ours, "residual")
    with pytest.raises(ValueError, match="expected a predictor or refiner checkpoint"):
        load_checkpoint(gp, ("predictor", "refiner"))


def test_wrong_version(tmp_path):
    torch = pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint

    ckpt = torch.load(PKG / "residual" / "checkpoints" / "dnn.pt", weights_only=True)
    torch.save({**ckpt, "format_version": 1}, tmp_path / "old.pt")
    with pytest.raises(
        ValueError,
        match=r"old\.pt: checkpoint format version 1 is not supported \(this code reads version 3\)",
    ):
        load_checkpoint(tmp_path / "old.pt", "residual")


def test_not_a_checkpoint(tmp_path):
    torch = pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint

    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match=r"junk\.pt: not a readable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt", "residual")
    torch.save({"points": np.zeros(3)}, tmp_path / "pickled.pt")  # numpy: needs the full unpickler
    with pytest.raises(
        ValueError, match=r"pickled\.pt: not a readable checkpoint \(torch.load with weights_only=True"
    ):
        load_checkpoint(tmp_path / "pickled.pt", "residual")
    torch.save({"weights": torch.zeros(3)}, tmp_path / "dict.pt")
    with pytest.raises(ValueError, match=r"dict\.pt: not a swarmrt checkpoint"):
        load_checkpoint(tmp_path / "dict.pt", "residual")


def test_save_stores_only_what_weights_only_loads(tmp_path):
    torch = pytest.importorskip("torch")
    from swarmrt.checkpoint import load_checkpoint, make_checkpoint, save_checkpoint

    state = {"a": np.arange(3.0), "b": np.float64(0.5), "c": [np.int64(2), (1, 2)], "d": torch.ones(2)}
    path = save_checkpoint(tmp_path / "r.pt", make_checkpoint("residual", "x", {}, {}, state, data_hash="h"))
    back = load_checkpoint(path, "residual")
    assert back["state_dict"]["a"].dtype == torch.float64 and back["state_dict"]["b"] == 0.5
    assert back["state_dict"]["c"] == [2, (1, 2)] and back["provenance"]["data_hash"] == "h"
    with pytest.raises(TypeError, match=r"checkpoint.state_dict.obj: cannot store a object"):
        make_checkpoint("residual", "x", {}, {}, {"obj": object()})
    assert not list(tmp_path.glob(".*tmp*"))


def test_trainers_name_a_bad_set_key(tmp_path, capsys):
    pytest.importorskip("torch")
    from swarmrt.predictor import refine
    from swarmrt.predictor import train as predictor_train
    from swarmrt.residual import train as residual_train

    out = str(tmp_path / "x.pt")
    assert predictor_train.main(["--data", str(tmp_path), "--out", out, "--set", "bogus=1"]) == 2
    assert "swarmrt train predictor: bogus: Extra inputs are not permitted" in capsys.readouterr().err
    assert refine.main(["--predictor", out, "--data", str(tmp_path), "--out", out, "--set", "bogus=1"]) == 2
    assert "swarmrt train refiner: bogus: Extra inputs are not permitted" in capsys.readouterr().err
    assert (
        residual_train.main(["--model", "dnn", "--data", str(tmp_path), "--out", out, "--set", "bogus=1"])
        == 2
    )
    assert "swarmrt train residual: bogus: Extra inputs are not permitted" in capsys.readouterr().err


def test_import_does_not_import_torch():
    code = "import sys, swarmrt.checkpoint; assert 'torch' not in sys.modules, 'torch imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def _round(a: np.ndarray) -> list:
    """10 significant digits: far below the tolerance, and a third of the file of full ``repr``s."""
    return np.vectorize(lambda x: float(f"{x:.10g}"), otypes=[float])(a).tolist()


def _update() -> None:
    """Rewrite ``data/checkpoint_outputs.json`` from the checkpoints as they are now (after a retraining)."""
    from swarmrt.fileio import atomic_write_text

    out = {rel(p): {k: _round(v) for k, v in forward(p).items()} for p in SHIPPED}
    lines = [f"  {json.dumps(k)}: {json.dumps(v)}" for k, v in out.items()]
    atomic_write_text(EXPECTED_FILE, "{\n" + ",\n".join(lines) + "\n}\n")
    print(f"wrote {EXPECTED_FILE} ({len(out)} checkpoints)")


if __name__ == "__main__":
    if sys.argv[1:] != ["--update"]:
        sys.exit("usage: python tests/unit/test_checkpoints.py --update")
    _update()
