"""The control-log CSV (swarmrt/dataset/controllog.py): round trip, Delta from mass, errors naming line and
column, the export of a swarmrt dataset, and training on a folder of control logs."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from swarmrt.dataformat import CONTROL_COLUMNS, ControlLog, sha256
from swarmrt.dataset.controllog import ControlLogError, controllog_text, read_controllog
from swarmrt.residual.data import windows_from_control_log, windows_from_logs

DT = 0.05


def _log(n: int = 60, uavs: int = 2, seed: int = 0, gap: bool = True) -> ControlLog:
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    if gap:
        k = np.r_[k[: n // 2], k[n // 2 :] + 5]  # a 5-tick gap in the middle
    t = 3.0 + k * DT
    rows = [(kk, tt, i) for i in range(uavs) for kk, tt in zip(k, t, strict=True)]
    kk = np.array([r[0] for r in rows])
    return ControlLog(
        "rec",
        np.array([r[1] for r in rows]),
        kk,
        np.array([r[2] for r in rows]),
        rng.normal(size=(len(rows), 9)),
        rng.normal(size=(len(rows), 3)) + [0, 0, 9.81],
        rng.normal(size=(len(rows), 3)),
    )


def test_round_trip_is_bit_equal(tmp_path):
    log = _log()
    f = tmp_path / "rec.controllog.csv"
    f.write_text(controllog_text(log))
    back = read_controllog(f, dt=DT)
    assert back.scenario == "rec" and back.meta["ids"] == ["uav0", "uav1"]
    for name in ("t", "uav", "omega", "u", "delta"):
        assert np.array_equal(getattr(back, name), getattr(log, name)), name
    assert np.array_equal(back.k - back.k.min(), log.k - log.k.min())
    w0, w1 = windows_from_control_log(log, 4, 3), windows_from_control_log(back, 4, 3)
    assert len(w0) == 2 * 2 * (30 - 7 + 1)  # two segments (the gap) per vehicle
    for name in ("hist", "plan", "target"):
        assert np.array_equal(getattr(w0, name), getattr(w1, name))


def test_delta_formed_from_mass_column_and_argument(tmp_path):
    # hover at 2 kg with a known 0.5 N push down: a_z = (u_z - 2 g - 0.5) / 2, so Delta_z = 0.5
    m, g = 2.0, 9.81
    uz = m * g + 1.0
    az = (uz - m * g - 0.5) / m
    head = "t,id,px,py,pz,vx,vy,vz,ax,ay,az,ux,uy,uz"
    rows = [f"{0.05 * i},a,0,0,1,0,0,0,0,0,{az},0.3,0,{uz}" for i in range(5)]
    f = tmp_path / "m.csv"
    f.write_text("# a comment\n" + head + ",mass\n" + "\n".join(r + ",2.0" for r in rows) + "\n")
    log = read_controllog(f)
    assert np.allclose(log.delta, [[0.3, 0.0, 0.5]] * 5)
    assert "mass column" in log.meta["delta_source"]
    f2 = tmp_path / "m2.csv"
    f2.write_text(head + "\n" + "\n".join(rows) + "\n")
    with pytest.raises(ControlLogError, match="mass"):
        read_controllog(f2)
    assert np.allclose(read_controllog(f2, mass=2.0).delta[:, 2], 0.5)


GOOD = "t,id,px,py,pz,vx,vy,vz,ax,ay,az,ux,uy,uz,dx,dy,dz"


@pytest.mark.parametrize(
    ("body", "match"),
    [
        ("t,id,px,py,pz\n0,a,0,0,0\n", r"lacks column\(s\) \['vx'"),
        (
            GOOD + "\n0,a" + ",0" * 15 + "\n0.05,a,0,x" + ",0" * 13 + "\n",
            r"line 3, column 4 \(py\): not a number",
        ),
        (GOOD + "\n0,a" + ",0" * 15 + "\n0.05,a" + ",0" * 14 + "\n", "line 3 has 16 fields"),
        (
            GOOD + "\n0.1,a" + ",0" * 15 + "\n0.05,a" + ",0" * 15 + "\n",
            r"line 3, column t: time 0.05 does not",
        ),
        (GOOD + "\n0,a" + ",0" * 15 + "\n0.07,a" + ",0" * 15 + "\n", "line 3, column t: 0.07 is not on the"),
        (
            GOOD + "\n0,a" + ",0" * 15 + "\n0.05,a,0,0,nan" + ",0" * 12 + "\n",
            r"line 3, column 5 \(pz\): non-finite",
        ),
        (GOOD + ",qw,qx,qy,qz\n0,a" + ",0" * 15 + ",1,1,0,0\n", "line 2, columns qw..qz: quaternion norm"),
        ("t,id,px,py,pz,vx,vy,vz,ax,ay,az,ux,uy,uz,dx,dy\n", r"has \['dx', 'dy'\] but not all"),
        (GOOD + "\n", "no data rows"),
    ],
)
def test_bad_input_names_line_and_column(tmp_path, body, match):
    f = tmp_path / "bad.csv"
    f.write_text(body)
    with pytest.raises(ControlLogError, match=match):
        read_controllog(f, dt=DT)


def test_recording_splits_are_disjoint_time_blocks():
    log = _log(n=200, uavs=1, gap=False)
    w = {s: windows_from_logs([log], 2, 2, s) for s in ("train", "val", "test")}
    assert [len(w[s]) for s in w] == [140 - 3, 30 - 3, 30 - 3]
    assert len(windows_from_logs([log], 2, 2, None)) == 200 - 3
    first = {s: w[s].hist[0, 0, 0] for s in w}  # px of the first row of each split's first window
    assert first["train"] == log.omega[0, 0] and first["val"] == log.omega[140, 0]
    assert first["test"] == log.omega[170, 0]


def _fake_dataset(root, n: int = 80):
    """A minimal valid swarmrt dataset folder: one scenario, 2 UAVs, frames at 10 Hz, splits 70/15/15."""
    root.mkdir()
    log = _log(n=n, uavs=2, seed=3, gap=False)
    order = np.lexsort((log.uav, log.k))  # the dataset's row order: tick-major
    ctrl = ",".join(CONTROL_COLUMNS) + "\n"
    for r in order:
        vals = [log.t[r], log.k[r], log.uav[r], *log.omega[r], *log.u[r], *log.delta[r]]
        ctrl += (
            ",".join(repr(float(v)) if j not in (1, 2) else str(int(v)) for j, v in enumerate(vals)) + "\n"
        )
    (root / "S.control.csv").write_text(ctrl)
    ft = 3.0 + np.arange(n // 2) * 0.1
    lab = ["train"] * 28 + ["val"] * 6 + ["test"] * 6
    cols = ["t"] + [
        f"uav{i}_{q}" for i in range(2) for q in ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
    ]
    fr = ",".join([*cols, "intention", "sector", "split"]) + "\n"
    fr += "".join(f"{float(t)!r}" + ",0.0" * 18 + f",0,1,{s}\n" for t, s in zip(ft, lab, strict=True))
    (root / "S.frames.csv").write_text(fr)
    files = {k: {"path": f"S.{k}.csv", "sha256": sha256(root / f"S.{k}.csv")} for k in ("frames", "control")}
    cfg = "nmpc:\n  mass: 1.25\n  dt: 0.05\n"
    content = hashlib.sha256("".join(f["sha256"] for f in files.values()).encode()).hexdigest()
    man = {
        "schema_version": 1,
        "scenarios": {"S": {"files": files, "config": cfg}},
        "content_sha256": content,
    }
    (root / "manifest.json").write_text(json.dumps(man))
    return log


def test_export_of_a_dataset_round_trips_to_the_same_windows(tmp_path):
    from swarmrt.dataformat import Dataset
    from swarmrt.dataset.controllog_export import export_dataset

    _fake_dataset(tmp_path / "ds")
    ds = Dataset(tmp_path / "ds")
    for split in ("test", None):
        out = tmp_path / f"csv_{split}"
        (f,) = export_dataset(tmp_path / "ds", out, split)
        back = read_controllog(f, dt=DT)
        assert back.meta["ids"] == ["uav0", "uav1"] and "measured" in back.meta["delta_source"]
        frames = ds.frames("S")
        w0 = windows_from_control_log(ds.control("S"), 3, 2, 1, split, frames if split else None)
        w1 = windows_from_control_log(back, 3, 2)
        assert len(w0) == len(w1) > 0
        for name in ("hist", "plan", "target"):
            assert np.array_equal(getattr(w0, name), getattr(w1, name)), (split, name)
    assert f.read_text().splitlines()[1].endswith(",1.25")  # the nominal mass column


def test_train_residual_on_a_control_log_folder(tmp_path):
    from swarmrt.residual.train import main

    rec = tmp_path / "rec"
    rec.mkdir()
    for s in range(2):
        (rec / f"f{s}.csv").write_text(controllog_text(_log(n=120, uavs=1, seed=s, gap=False)))
    out = tmp_path / "dnn.pt"
    rc = main(
        ["--model", "dnn", "--data", str(rec), "--out", str(out), "--history", "4", "--horizon", "3",
         "--set", "epochs=1", "--no-progress", "--json", str(tmp_path / "m.json")]
    )  # fmt: skip
    assert rc == 0 and out.is_file()
    m = json.loads((tmp_path / "m.json").read_text())
    assert m["train_windows"] == 2 * (84 - 6) and m["eval"]["test"]["windows"] == 2 * (18 - 6)
    (rec / "bad.csv").write_text(GOOD + "\n0,a,0,x" + ",0" * 14 + "\n")
    assert main(["--model", "dnn", "--data", str(rec), "--out", str(out)]) == 2
