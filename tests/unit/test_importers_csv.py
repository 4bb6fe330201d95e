"""The plain track CSV ``t,id,x,y,z`` (``swarmrt.dataset.importers.load_tracks_csv``), from files written here."""

from __future__ import annotations

import numpy as np
import pytest

from swarmrt.dataset.importers import RecordingFormatError, load, load_tracks_csv


def _write(tmp_path, text: str, name: str = "f.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_two_ids_any_column_order_comments_and_duplicates(tmp_path):
    p = _write(
        tmp_path,
        "# exported by a test\nid,t,x,y,z,quality\n"
        "a,0.0,0,0,1,9\nb,0.0,5,5,2,9\na,0.1,0.1,0,1,9\na,0.1,0.1,0,1,9\n\nb,0.1,5,5.2,2,9\na,0.2,0.2,0,1.1,9\n",
    )
    for rec in (load_tracks_csv(p), load(p)):
        assert rec.agents() == ["a", "b"] and rec.meta["format"] == "tracks_csv"
        np.testing.assert_allclose(rec.tracks["a"].t, [0.0, 0.1, 0.2])
        np.testing.assert_allclose(rec.tracks["a"].pos[-1], [0.2, 0.0, 1.1])
        np.testing.assert_allclose(rec.tracks["b"].pos[:, 1], [5.0, 5.2])
        assert rec.meta["duplicates_dropped"] == 1 and rec.rate_hz == pytest.approx(10.0)
    t, pos = load(p).frames(10.0)
    assert pos.shape == (3, 2, 3) and np.isnan(pos[2, 1]).all()


@pytest.mark.parametrize(
    "text, match",
    [
        ("t,id,x,y\n0,1,0,0\n", r"line 1: header .* lacks column\(s\) \['z'\]"),
        ("t,id,x,y,z\n0,1,0,0,0\n0.1,1,0,abc,0\n", r"line 3, column 4 \(y\): not a number: 'abc'"),
        ("t,id,x,y,z\n0,1,0,0,0\n0.1,1,0,0\n", r"line 3 has 4 fields, the header has 5"),
        ("t,id,x,y,z\n0,1,0,0,0\n0.1,1,0,0,nan\n", r"line 3, column 5 \(z\): non-finite value 'nan'"),
        ("t,id,x,y,z\n0,,0,0,0\n", r"line 2, column 2 \(id\): empty id"),
        ("t,id,x,y,z\n0.2,7,0,0,0\n0.1,7,0,0,0\n", r"non-increasing timestamps at line 3"),
        ("t,id,x,y,z\n", "no data rows"),
        ("# only a comment\n", "empty file"),
    ],
)
def test_bad_input_names_line_and_column(tmp_path, text, match):
    p = _write(tmp_path, text)
    with pytest.raises(RecordingFormatError, match=match) as e:
        load_tracks_csv(p)
    assert str(p) in str(e.value)


def test_rate_from_the_longest_track(tmp_path):
    rec = load(_write(tmp_path, "t,id,x,y,z\n0,a,0,0,0\n0,b,1,1,1\n0.05,b,1,1,1.1\n0.1,b,1,1,1.2\n"))
    assert len(rec.tracks["a"].t) == 1 and rec.rate_hz == pytest.approx(20.0)


def test_load_keeps_other_csv_pose_files_on_the_pose_parser(tmp_path):
    p = _write(tmp_path, "timestamp,tx,ty,tz\n0,0,0,0\n0.1,1,0,0\n0.2,2,0,0\n")
    rec = load(p)
    assert rec.meta["format"] == "pose_csv" and rec.agents() == ["f"]
    with pytest.raises(RecordingFormatError, match="lacks column"):
        load_tracks_csv(p)
