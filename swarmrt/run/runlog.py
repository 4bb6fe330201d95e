"""The run folder: what a finished run leaves on disk, every file written atomically.

Layout of ``out_dir`` (created if missing)::

    metrics.json        the ``metrics`` dict (strict JSON; NaN/inf -> null, see swarmrt.fileio)
    ticks.csv           one row per tick, columns below
    trajectories_3d.png 3-D trajectories with ground projection
    distances.png       pair distances vs d_ref and d_min
    tracking.png        tracking error per UAV

``ticks.csv`` columns, in order (SI units: s, m)::

    t,
    uav{i}_x, uav{i}_y, uav{i}_z, uav{i}_ref_x, uav{i}_ref_y, uav{i}_ref_z, uav{i}_track_err   for i = 0..M-1
    d_{i}_{j}                                                                                  for each pair
    <extra columns>                                                                            in given order

Floats are written with Python's shortest round-trip ``repr`` (``nan``/``inf`` spelled as such), so
:func:`read_ticks_csv` gives the arrays back bit for bit.

Two writers make the same file: :func:`write_ticks_csv` (whole table, atomically) and :class:`TicksAppender`
(the supervisor during a run: header first, then whole rows appended and flushed about once per second, so a
killed run leaves every row up to the last flush). An appended file can end in a half-written line only if
the writer died inside a write; ``read_ticks_csv(path, partial=True)`` drops such a tail, and an appender
reopened on the file (a restarted supervisor) cuts it off before appending.
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmrt.fileio import PathLike, atomic_open, atomic_write_json
from swarmrt.metrics import DRef, Pair, all_pairs, pair_distances, tracking_errors

METRICS_JSON = "metrics.json"
TICKS_CSV = "ticks.csv"
PLOT_TRAJECTORIES = "trajectories_3d.png"
PLOT_DISTANCES = "distances.png"
PLOT_TRACKING = "tracking.png"

_AXES = ("x", "y", "z")
_RE_POS = re.compile(r"^uav(\d+)_([xyz])$")
_RE_REF = re.compile(r"^uav(\d+)_ref_([xyz])$")
_RE_ERR = re.compile(r"^uav(\d+)_track_err$")
_RE_PAIR = re.compile(r"^d_(\d+)_(\d+)$")
_EOL = "\r\n"  # what csv.writer ends its rows with: both writers make the same bytes


def _reserved(name: str) -> bool:
    return name == "t" or any(r.match(name) for r in (_RE_POS, _RE_REF, _RE_ERR, _RE_PAIR))


@dataclass
class Ticks:
    """Contents of ``ticks.csv``: ``t`` (K,) [s], ``pos``/``ref`` (K, M, 3) [m], ``track_err`` (K, M) [m],
    ``pair_dist`` (K, P) [m] for ``pairs``, ``extra`` name -> (K,), and ``dropped_rows``: trailing rows of a
    partial file left out by ``read_ticks_csv(partial=True)``."""

    t: np.ndarray
    pos: np.ndarray
    ref: np.ndarray
    track_err: np.ndarray
    pair_dist: np.ndarray
    pairs: list[Pair]
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    dropped_rows: int = 0


def _fmt(x: float) -> str:
    return repr(float(x))


def write_ticks_csv(
    path: PathLike,
    *,
    t: np.ndarray,
    pos: np.ndarray,
    ref: np.ndarray,
    pairs: Sequence[Pair] | None = None,
    extra_columns: Mapping[str, np.ndarray] | None = None,
) -> Path:
    """Write ``ticks.csv`` (layout in the module docstring) atomically; ``pairs=None`` means all pairs."""
    t = np.asarray(t, dtype=float).reshape(-1)
    pos = np.asarray(pos, dtype=float)
    ref = np.asarray(ref, dtype=float)
    k, m = t.shape[0], pos.shape[1] if pos.ndim == 3 else -1
    if pos.shape != (k, m, 3) or ref.shape != pos.shape:
        raise ValueError(f"need t (K,), pos and ref (K, M, 3); got {t.shape}, {pos.shape}, {ref.shape}")
    err = tracking_errors(pos, ref)
    dist, pairs = pair_distances(pos, pairs)
    extra = {str(n): np.asarray(v, dtype=float).reshape(-1) for n, v in (extra_columns or {}).items()}
    for name, col in extra.items():
        if _reserved(name):
            raise ValueError(f"extra column name {name!r} collides with a ticks.csv column")
        if col.shape != (k,):
            raise ValueError(f"extra column {name!r} must have shape ({k},), got {col.shape}")

    header = ticks_header(m, pairs, list(extra))
    blocks = [t[:, None]]
    for i in range(m):
        blocks += [pos[:, i], ref[:, i], err[:, i, None]]
    blocks.append(dist)
    blocks += [c[:, None] for c in extra.values()]
    table = np.concatenate(blocks, axis=1) if k else np.zeros((0, len(header)))

    with atomic_open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for row in table:
            w.writerow([_fmt(x) for x in row])
    return Path(path)


def ticks_header(m: int, pairs: Sequence[Pair], extra: Sequence[str] = ()) -> list[str]:
    """Column names of ``ticks.csv`` for ``m`` UAVs, ``pairs`` and ``extra`` columns (module docstring)."""
    header = ["t"]
    for i in range(m):
        header += [f"uav{i}_{a}" for a in _AXES] + [f"uav{i}_ref_{a}" for a in _AXES] + [f"uav{i}_track_err"]
    return header + [f"d_{i}_{j}" for i, j in pairs] + list(extra)


class TicksAppender:
    """``ticks.csv`` written while the run goes: :meth:`append` one tick at a time, :meth:`flush` to disk.

    Opening an empty or missing file writes the header. Opening an existing file (a restarted writer)
    checks that its header is the same (ValueError otherwise: another run's file is never appended to),
    cuts off a half-written last line, and appends after the rows already there (``rows_on_disk``).
    Each flush is one ``os.write`` of whole lines on an ``O_APPEND`` descriptor (then ``fsync`` unless
    ``sync=False``): a reader, or a killed writer's folder, has whole rows up to the last flush.
    ``pos``/``ref`` (M, 3) [m], ``t`` [s]; ``extra`` names extra columns (after the pairs), one value each.
    """

    def __init__(
        self, path: PathLike, m: int, pairs: Sequence[Pair] | None = None, extra: Sequence[str] = ()
    ) -> None:
        self.path, self.m = Path(path), int(m)
        self.pairs = all_pairs(self.m) if pairs is None else [(int(i), int(j)) for i, j in pairs]
        self.extra = [str(e) for e in extra]
        self.header = ticks_header(self.m, self.pairs, self.extra)
        self._buf: list[str] = []
        self.rows_on_disk = self._prepare()
        self.rows = self.rows_on_disk
        self._fd: int | None = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        if self.rows_on_disk < 0:  # new file: header first
            self.rows_on_disk = self.rows = 0
            self._write(",".join(self.header) + _EOL)

    def _prepare(self) -> int:
        """Rows already in the file (-1: no file or no header yet); cuts a partial last line."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return -1
        end = data.rfind(b"\n") + 1
        if end < len(data):
            with open(self.path, "r+b") as f:  # a writer died inside a write: drop the half line
                f.truncate(end)
        if end == 0:
            return -1
        lines = data[:end].decode("utf-8").splitlines()
        if lines[0].split(",") != self.header:
            raise ValueError(
                f"{self.path}: its header is not this run's ({len(lines[0].split(','))} columns, expected "
                f"{len(self.header)}): not appending to another run's ticks.csv"
            )
        return len(lines) - 1

    def append(self, t: float, pos: np.ndarray, ref: np.ndarray, extra: Sequence[float] = ()) -> None:
        """Buffer one tick's row (written by the next :meth:`flush`); ``extra``: one value per extra column."""
        if len(extra) != len(self.extra):
            raise ValueError(f"{len(extra)} extra values for the extra columns {self.extra}")
        pos = np.asarray(pos, dtype=float).reshape(1, self.m, 3)
        ref = np.asarray(ref, dtype=float).reshape(1, self.m, 3)
        err = tracking_errors(pos, ref)[0]  # the same functions as write_ticks_csv: the same bytes
        dist = pair_distances(pos, self.pairs)[0][0]
        pos, ref = pos[0], ref[0]
        vals = [float(t)]
        for i in range(self.m):
            vals += [*pos[i], *ref[i], err[i]]
        vals += [*dist, *extra]
        self._buf.append(",".join(_fmt(x) for x in vals) + _EOL)
        self.rows += 1

    def flush(self, sync: bool = True) -> int:
        """Write the buffered rows (a killed writer keeps them); ``sync`` also fsyncs (a power cut keeps
        them too). Returns how many rows were written."""
        n = len(self._buf)
        if n:
            self._write("".join(self._buf), sync)
            self._buf.clear()
            self.rows_on_disk += n
        elif sync and self._fd is not None:
            os.fsync(self._fd)
        return n

    def _write(self, text: str, sync: bool = True) -> None:
        if self._fd is None:
            raise ValueError(f"{self.path}: appender is closed")
        data = text.encode("utf-8")
        while data:
            data = data[os.write(self._fd, data) :]
        if sync:
            os.fsync(self._fd)

    def close(self) -> None:
        """Flush and close (idempotent)."""
        if self._fd is not None:
            self.flush()
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> TicksAppender:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_ticks_csv(path: PathLike, partial: bool = False) -> Ticks:
    """Read a ``ticks.csv`` written by :func:`write_ticks_csv` or :class:`TicksAppender` back into arrays.

    ``partial=True`` (a file whose writer may have been killed): a last line without its newline, and
    trailing rows that do not parse or have the wrong number of fields, are dropped (counted in
    ``Ticks.dropped_rows``) instead of raising.
    """
    with open(path, newline="", encoding="utf-8") as f:
        text = f.read()
    dropped = 0
    if partial and text and not text.endswith("\n"):
        text, dropped = text[: text.rfind("\n") + 1], 1
    rows = [r for r in csv.reader(io.StringIO(text)) if r]
    if not rows or not rows[0] or rows[0][0] != "t":
        raise ValueError(f"{path}: not a ticks.csv (first column must be 't')")
    header, body = rows[0], rows[1:]
    if partial:
        good = 0
        for r in body:
            try:
                if len(r) != len(header):
                    raise ValueError
                [float(x) for x in r]
            except ValueError:
                break
            good += 1
        dropped += len(body) - good
        body = body[:good]
    data = np.array([[float(x) for x in r] for r in body], dtype=float).reshape(len(body), len(header))
    m = 1 + max((int(mt.group(1)) for h in header if (mt := _RE_POS.match(h))), default=-1)
    k = data.shape[0]
    pos, ref = np.full((k, m, 3), np.nan), np.full((k, m, 3), np.nan)
    err = np.full((k, m), np.nan)
    pairs: list[Pair] = []
    pair_cols: list[np.ndarray] = []
    extra: dict[str, np.ndarray] = {}
    for c, h in enumerate(header):
        col = data[:, c]
        if h == "t":
            t = col.copy()
        elif mt := _RE_POS.match(h):
            pos[:, int(mt.group(1)), _AXES.index(mt.group(2))] = col
        elif mt := _RE_REF.match(h):
            ref[:, int(mt.group(1)), _AXES.index(mt.group(2))] = col
        elif mt := _RE_ERR.match(h):
            err[:, int(mt.group(1))] = col
        elif mt := _RE_PAIR.match(h):
            pairs.append((int(mt.group(1)), int(mt.group(2))))
            pair_cols.append(col)
        else:
            extra[h] = col.copy()
    dist = np.stack(pair_cols, axis=1) if pair_cols else np.zeros((k, 0))
    return Ticks(
        t=t, pos=pos, ref=ref, track_err=err, pair_dist=dist, pairs=pairs, extra=extra, dropped_rows=dropped
    )


def write_run_folder(
    out_dir: PathLike,
    *,
    t: np.ndarray,
    pos: np.ndarray,
    ref: np.ndarray,
    pairs: Sequence[Pair] | None,
    d_ref: DRef | None,
    metrics: Mapping[str, object],
    extra_columns: Mapping[str, np.ndarray] | None = None,
    d_min: float | None = None,
    plots: bool = True,
    ticks: bool = True,
) -> dict[str, Path]:
    """Write the run folder (layout in the module docstring); returns ``{file name: path}``.

    ``t`` (K,) [s]; ``pos``/``ref`` (K, M, 3) [m]; ``pairs`` the pairs whose distances are logged and plotted
    (None: all pairs); ``d_ref`` desired distances (see :mod:`swarmrt.metrics`); ``d_min`` [m] the safety
    separation drawn in ``distances.png``; ``plots=False`` skips the PNGs; ``ticks=False`` leaves
    ``ticks.csv`` as it is (a :class:`TicksAppender` already wrote it).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    pos = np.asarray(pos, dtype=float)
    pairs = all_pairs(pos.shape[1]) if pairs is None else list(pairs)
    written = {METRICS_JSON: atomic_write_json(out / METRICS_JSON, dict(metrics))}
    if ticks:
        written[TICKS_CSV] = write_ticks_csv(
            out / TICKS_CSV, t=t, pos=pos, ref=ref, pairs=pairs, extra_columns=extra_columns
        )
    else:
        written[TICKS_CSV] = out / TICKS_CSV
    if plots:
        from swarmrt import plots as _plots  # matplotlib only when figures are wanted

        written[PLOT_TRAJECTORIES] = _plots.plot_trajectories_3d(pos, ref, out / PLOT_TRAJECTORIES)
        written[PLOT_DISTANCES] = _plots.plot_distances(t, pos, pairs, d_ref, d_min, out / PLOT_DISTANCES)
        written[PLOT_TRACKING] = _plots.plot_tracking(t, pos, ref, out / PLOT_TRACKING)
    return written
