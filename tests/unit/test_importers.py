"""Importers on the real recordings in ../shared/data/real (skipped when absent) and on small synthetic files."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from swarmrt.dataset.importers import (
    Recording,
    RecordingFormatError,
    load,
    load_eth_ucy,
    load_eth_ucy_scene,
    load_euroc_csv,
    load_pose_csv,
    load_tum,
    load_ulog,
)
from swarmrt.trajectory import Trajectory4D

REAL = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"


def real(sub: str) -> Path:
    p = REAL / sub
    if not p.exists():
        pytest.skip(f"real data not available: {p}")
    return p


def only_track(rec: Recording) -> Trajectory4D:
    assert len(rec.tracks) == 1
    return next(iter(rec.tracks.values()))


# --- real files -------------------------------------------------------------------------------------------


@pytest.mark.parametrize("name, n", [("sample_log_small.ulg", 636), ("sample_appended_multiple.ulg", 95)])
def test_ulog_real_files(name: str, n: int) -> None:
    rec = load(real("px4_ulog") / name)
    tr = only_track(rec)
    assert rec.meta["format"] == "ulog" and tr.t.shape == (n,) and tr.vel is not None
    assert np.all(np.diff(tr.t) > 0) and tr.t[0] > 1.0  # µs since boot → s
    span = tr.pos.max(0) - tr.pos.min(0)
    assert span[0] == 0.0 and span[1] == 0.0  # README: x range 0 (the vehicles barely move)
    assert span[2] <= 1.051  # README "z range <= 1.05 m" (actual 1.0506)
    assert np.all(tr.pos[:, 2] > 0)  # NED z < 0 (above origin) → ENU z > 0


def test_ulog_wrong_topic_lists_available() -> None:
    f = real("px4_ulog") / "sample_log_small.ulg"
    with pytest.raises(
        RecordingFormatError, match=r"sample_log_small\.ulg.*'no_such_topic'.*vehicle_local_position"
    ):
        load_ulog(f, topic="no_such_topic")


def uzh_files() -> list[Path]:
    return sorted(real("uzh_fpv_10hz").glob("*_with_gt.txt"))


def test_uzh_fpv_every_file() -> None:
    files = uzh_files()
    assert len(files) == 12
    vmax_all = 0.0
    for f in files:
        rec = load(f)  # .txt with a comma header → pose CSV
        tr = only_track(rec)
        assert rec.meta["format"] == "pose_csv" and rec.meta["units"]["t"] == "s"
        assert rec.rate_hz == pytest.approx(10.0, rel=0.02), f
        speed = np.linalg.norm(np.diff(tr.pos, axis=0), axis=1) / np.diff(tr.t)
        assert speed.max() > 4.0, f  # every flight reaches several m/s
        vmax_all = max(vmax_all, float(speed.max()))
    assert 11.0 < vmax_all < 13.0  # README: up to ~12 m/s


def test_eth_test_split_and_constant_velocity_reference() -> None:
    """CV baseline, deterministic: every window of 20 consecutive samples of one pedestrian (8 observed, 12
    predicted at 0.4 s); prediction = last observed position + k * (last observed step). README: eth 1.08/2.28."""
    (rec,) = load_eth_ucy_scene(real("eth_ucy"), "eth", "test")
    assert rec.name == "eth/test/biwi_eth" and len(rec.agents()) > 1 and rec.rate_hz == 2.5
    ade, fde = [], []
    for tr in rec.tracks.values():
        assert np.allclose(tr.pos[:, 2], 0.0)
        assert np.allclose(np.diff(tr.t), 0.4)
        for s in range(tr.pos.shape[0] - 19):
            w = tr.pos[s : s + 20, :2]
            pred = w[7] + np.outer(np.arange(1, 13), w[7] - w[6])
            err = np.linalg.norm(pred - w[8:], axis=1)
            ade.append(err.mean())
            fde.append(err[-1])
    assert np.mean(ade) == pytest.approx(1.08, abs=0.01) and np.mean(fde) == pytest.approx(2.28, abs=0.01)


def test_eth_ucy_frames_grid() -> None:
    rec = load_eth_ucy(real("eth_ucy") / "eth" / "test" / "biwi_eth.txt")
    t, pos = rec.frames()
    assert pos.shape == (t.shape[0], len(rec.agents()), 3)
    assert np.allclose(np.diff(t), 0.4)
    present = np.isfinite(pos[..., 0]).sum()
    assert present == sum(tr.t.shape[0] for tr in rec.tracks.values())  # grid hits every annotated frame


# --- synthetic EuRoC / TUM ----------------------------------------------------------------------------------


def test_euroc_csv_ns_to_s(tmp_path: Path) -> None:
    f = tmp_path / "data.csv"
    f.write_text(
        "#timestamp [ns],p_RS_R_x [m],p_RS_R_y [m],p_RS_R_z [m],q_RS_w [],q_RS_x [],q_RS_y [],q_RS_z [],"
        "v_RS_R_x [m s^-1],v_RS_R_y [m s^-1],v_RS_R_z [m s^-1]\n"
        "1403636579758555392,4.688,-1.786,0.783,0.534,-0.153,-0.827,-0.082,1.0,2.0,3.0\n"
        "1403636579763555584,4.688,-1.786,0.787,0.534,-0.153,-0.827,-0.082,1.0,2.0,3.5\n"
        "1403636579768555520,4.689,-1.787,0.790,0.534,-0.153,-0.827,-0.082,1.0,2.0,4.0\n"
    )
    for rec in (load_euroc_csv(f), load(f)):
        tr = only_track(rec)
        assert rec.meta["format"] == "euroc" and rec.meta["units"]["t"] == "s (file: ns)"
        assert tr.t[0] == pytest.approx(1403636579.758555, abs=1e-5)
        assert np.allclose(np.diff(tr.t), 0.005, atol=1e-6) and rec.rate_hz == pytest.approx(200.0, rel=1e-3)
        assert np.allclose(tr.pos[2], [4.689, -1.787, 0.790]) and np.allclose(tr.vel[:, 2], [3.0, 3.5, 4.0])


def test_euroc_names_imply_ns_without_unit(tmp_path: Path) -> None:
    f = tmp_path / "gt.csv"
    f.write_text("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m]\n1000000000,0,0,0\n")
    assert only_track(load_pose_csv(f)).t[0] == pytest.approx(1.0)


def test_tum_seconds_and_comments(tmp_path: Path) -> None:
    f = tmp_path / "traj.txt"
    f.write_text(
        "# ground truth, freiburg1\n# timestamp tx ty tz qx qy qz qw\n"
        "1305031102.175304 1.3405 0.6266 1.6575 0.6574 0.6126 -0.2949 -0.3248\n"
        "1305031102.211214 1.3303 0.6256 1.6464 0.6579 0.6161 -0.2932 -0.3189\n"
        "1305031102.211214 9.0 9.0 9.0 0 0 0 1\n"  # duplicate timestamp: dropped, first kept
        "1305031102.243211 1.3160 0.6254 1.6302 0.6609 0.6199 -0.2893 -0.3086\n"
    )
    for rec in (load_tum(f), load(f)):
        tr = only_track(rec)
        assert rec.meta["format"] == "tum" and rec.meta["units"]["t"] == "s"
        assert tr.t.shape == (3,) and rec.meta["duplicates_dropped"] == 1
        assert tr.t[0] == pytest.approx(1305031102.175304) and np.allclose(
            tr.pos[1], [1.3303, 0.6256, 1.6464]
        )


def test_tum_headerless_ns_detected_by_step(tmp_path: Path) -> None:
    f = tmp_path / "ns.txt"
    f.write_text("".join(f"{5_000_000_000 + k * 10_000_000} {k} 0 1 0 0 0 1\n" for k in range(5)))
    rec = load(f)
    assert rec.meta["units"]["t"] == "s (file: ns)" and only_track(rec).t[1] == pytest.approx(5.01)


def test_frames_nan_outside_each_track() -> None:
    a = Trajectory4D.from_grid(0.0, 1.0, np.outer(np.arange(4), [1.0, 0, 0]))
    b = Trajectory4D.from_grid(2.0, 1.0, np.ones((4, 3)))
    rec = Recording("two", {"a": a, "b": b}, 1.0)
    assert rec.duration == 5.0 and rec.agents() == ["a", "b"]
    t, pos = rec.frames(2.0)
    assert t.shape == (11,) and pos.shape == (11, 2, 3)
    assert np.allclose(pos[:7, 0, 0], np.arange(7) / 2) and np.all(np.isnan(pos[7:, 0]))
    assert np.all(np.isnan(pos[:4, 1])) and np.allclose(pos[4:, 1], 1.0)


# --- bad files -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name, content, problem",
    [
        ("empty.csv", "", "empty file"),
        ("blank.txt", "\n# only a comment\n", "empty file"),
        ("garbage.csv", "hello world\nthis is, not a pose file\n", "non-numeric value at line 2"),
        ("text.txt", "frame agent x y\n10 1 abc 2.0\n", "non-numeric value at line 2"),
        ("missing.csv", "timestamp,tx,ty\n0.0,1,2\n0.1,1,2\n", "missing position column"),
        ("short_row.csv", "timestamp,tx,ty,tz\n0.0,1,2,3\n0.1,1,2\n", "line 3 has 3 columns"),
        (
            "backwards.csv",
            "timestamp,tx,ty,tz\n0.0,1,2,3\n0.2,1,2,3\n0.1,1,2,3\n",
            "non-increasing timestamps at line 4",
        ),
        ("eth_back.txt", "10\t1\t0\t0\n20\t1\t1\t0\n15\t1\t2\t0\n", "non-increasing timestamps at line 3"),
        ("five.txt", "1 2 3 4 5\n", "neither ETH/UCY"),
        ("traj.xyz", "0 1 2 3\n", "unknown recording format"),
    ],
)
def test_bad_text_files_raise_named_error(tmp_path: Path, name: str, content: str, problem: str) -> None:
    f = tmp_path / name
    f.write_text(content)
    with pytest.raises(RecordingFormatError, match=re.escape(name) + ".*" + re.escape(problem)):
        load(f)


def test_binary_garbage_and_bad_ulog(tmp_path: Path) -> None:
    junk = bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8))
    for name in ("junk.csv", "junk.ulg"):
        (tmp_path / name).write_bytes(junk)
        with pytest.raises(RecordingFormatError, match=re.escape(name)):
            load(tmp_path / name)
    (tmp_path / "empty.ulg").write_bytes(b"")
    with pytest.raises(RecordingFormatError, match=r"empty\.ulg.*not a readable ULog"):
        load_ulog(tmp_path / "empty.ulg")


def test_missing_file_is_file_not_found(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="nope.csv"):
        load(tmp_path / "nope.csv")
