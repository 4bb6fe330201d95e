"""Tests for swarmrt.run.runlog: the run folder and the ticks.csv round trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from swarmrt.metrics import run_metrics
from swarmrt.run.runlog import TicksAppender, read_ticks_csv, write_run_folder, write_ticks_csv


@pytest.fixture
def run():
    rng = np.random.default_rng(1)
    k, m = 25, 3
    t = 0.02 * np.arange(k) + 100.0
    ref = rng.uniform(-5, 5, (k, m, 3))
    pos = ref + 0.1 * rng.standard_normal((k, m, 3))
    pos[4, 2, 1] = np.nan  # a missing sample survives the round trip
    d_ref = np.full((m, m), 1.2)
    np.fill_diagonal(d_ref, 0.0)
    return t, pos, ref, d_ref


def test_run_folder_round_trip(tmp_path, run):
    t, pos, ref, d_ref = run
    out = tmp_path / "runs" / "r1"
    solve = np.linspace(0.1, 0.5, t.size)
    metrics = run_metrics(pos, ref, d_ref)
    written = write_run_folder(
        out,
        t=t,
        pos=pos,
        ref=ref,
        pairs=[(0, 1), (1, 2)],
        d_ref=d_ref,
        metrics=metrics,
        extra_columns={"solve_ms": solve, "deadline_miss": np.zeros(t.size)},
        d_min=0.5,
    )
    assert (
        sorted(p.name for p in out.iterdir())
        == sorted(written)
        == sorted(["metrics.json", "ticks.csv", "trajectories_3d.png", "distances.png", "tracking.png"])
    )
    for name in ("trajectories_3d.png", "distances.png", "tracking.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    back = json.loads((out / "metrics.json").read_text())
    assert back["ticks"] == 25 and back["min_separation_pair"] == list(metrics["min_separation_pair"])

    ticks = read_ticks_csv(out / "ticks.csv")
    np.testing.assert_array_equal(ticks.t, t)
    np.testing.assert_array_equal(ticks.pos, pos)  # bit-exact, NaN included
    np.testing.assert_array_equal(ticks.ref, ref)
    np.testing.assert_array_equal(ticks.track_err, np.linalg.norm(pos - ref, axis=-1))
    assert ticks.pairs == [(0, 1), (1, 2)]
    np.testing.assert_allclose(ticks.pair_dist[:, 1], np.linalg.norm(pos[:, 1] - pos[:, 2], axis=-1))
    assert list(ticks.extra) == ["solve_ms", "deadline_miss"]
    np.testing.assert_array_equal(ticks.extra["solve_ms"], solve)


def test_csv_header_and_defaults(tmp_path, run):
    t, pos, ref, _ = run
    p = write_ticks_csv(tmp_path / "ticks.csv", t=t, pos=pos, ref=ref)
    header = p.read_text().splitlines()[0].split(",")
    assert header[:8] == [
        "t",
        "uav0_x",
        "uav0_y",
        "uav0_z",
        "uav0_ref_x",
        "uav0_ref_y",
        "uav0_ref_z",
        "uav0_track_err",
    ]
    assert header[-3:] == ["d_0_1", "d_0_2", "d_1_2"]
    assert read_ticks_csv(p).extra == {}


def test_no_plots_and_bad_extra(tmp_path, run):
    t, pos, ref, d_ref = run
    written = write_run_folder(
        tmp_path, t=t, pos=pos, ref=ref, pairs=None, d_ref=d_ref, metrics={}, plots=False
    )
    assert sorted(written) == ["metrics.json", "ticks.csv"]
    with pytest.raises(ValueError):
        write_ticks_csv(tmp_path / "x.csv", t=t, pos=pos, ref=ref, extra_columns={"d_0_1": t})
    with pytest.raises(ValueError):
        write_ticks_csv(tmp_path / "x.csv", t=t, pos=pos, ref=ref, extra_columns={"short": t[:3]})
    with pytest.raises(ValueError):
        write_ticks_csv(tmp_path / "x.csv", t=t, pos=pos[:, :, :2], ref=ref)
    assert not (tmp_path / "x.csv").exists()


# ---------------------------------------------------------------------------------------- the appender
def _rows(run, n=None):
    t, pos, ref, _ = run
    n = t.size if n is None else n
    return t[:n], pos[:n], ref[:n]


def test_appender_writes_what_write_ticks_csv_writes(tmp_path, run):
    t, pos, ref = _rows(run)
    whole = write_ticks_csv(tmp_path / "whole.csv", t=t, pos=pos, ref=ref)
    with TicksAppender(tmp_path / "ticks.csv", pos.shape[1]) as app:
        assert (tmp_path / "ticks.csv").read_text().count("\n") == 1  # the header is on disk at once
        for k in range(10):
            app.append(t[k], pos[k], ref[k])
        assert (tmp_path / "ticks.csv").read_text().count("\n") == 1  # buffered until the flush
        assert app.flush() == 10 and app.rows_on_disk == 10
        assert read_ticks_csv(tmp_path / "ticks.csv").t.size == 10  # readable between flushes
        for k in range(10, t.size):
            app.append(t[k], pos[k], ref[k])
    assert (tmp_path / "ticks.csv").read_bytes() == whole.read_bytes()  # same format, byte for byte


def test_appender_reopened_cuts_a_half_line_and_appends(tmp_path, run):
    t, pos, ref = _rows(run)
    path = tmp_path / "ticks.csv"
    with TicksAppender(path, 3) as app:
        for k in range(12):
            app.append(t[k], pos[k], ref[k])
    full = path.read_text()
    path.write_text(full + full.splitlines()[5][:17])  # a writer killed inside a write
    with pytest.raises(ValueError):
        read_ticks_csv(path)  # the strict reader refuses it
    part = read_ticks_csv(path, partial=True)
    assert part.t.size == 12 and part.dropped_rows == 1
    with TicksAppender(path, 3) as app:  # a restarted supervisor
        assert app.rows_on_disk == 12
        for k in range(12, t.size):
            app.append(t[k], pos[k], ref[k])
    back = read_ticks_csv(path)
    np.testing.assert_array_equal(back.t, t)
    np.testing.assert_array_equal(back.pos, pos)


def test_appender_refuses_another_runs_file(tmp_path, run):
    t, pos, ref = _rows(run)
    write_ticks_csv(tmp_path / "ticks.csv", t=t, pos=pos, ref=ref, pairs=[(0, 1)])
    with pytest.raises(ValueError, match="header"):
        TicksAppender(tmp_path / "ticks.csv", 3)


def test_partial_reader_drops_a_short_or_garbled_tail(tmp_path, run):
    t, pos, ref = _rows(run)
    p = write_ticks_csv(tmp_path / "ticks.csv", t=t, pos=pos, ref=ref)
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:8]) + "1.0,2.0\n")  # a complete line with too few fields
    assert read_ticks_csv(p, partial=True).t.size == 7
    p.write_text("".join(lines[:8]) + lines[8].replace("0", "x", 1))
    assert read_ticks_csv(p, partial=True).t.size == 7
    p.write_text(lines[0])  # header only
    assert read_ticks_csv(p, partial=True).t.size == 0
