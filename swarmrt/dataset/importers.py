"""Importers: real recordings (PX4 ULog, EuRoC / TUM / UZH-FPV pose files, ETH/UCY, track CSV) → :class:`Recording`.

Every loader returns a :class:`Recording`: agent id → :class:`~swarmrt.trajectory.Trajectory4D` with absolute times
in seconds (on the file's own clock), positions in metres (velocities in m/s) in a z-up world frame, plus ``meta``.

Frames
  * PX4 ``vehicle_local_position`` is NED; it is converted to ENU: ``x_enu = y_ned, y_enu = x_ned, z_enu = -z_ned``
    (velocities likewise). Rows with non-finite x/y/z are dropped (``meta["nonfinite_dropped"]``).
  * EuRoC / TUM / UZH-FPV ground truth is kept as recorded (gravity-aligned, z up, arbitrary origin).
  * ETH/UCY is planar: x, y as given in metres, z = 0.

Pose-file detection (:func:`load_pose_csv`, also behind :func:`load_euroc_csv` and :func:`load_tum`):
  * delimiter: ``,`` if the first non-blank, non-``#`` line contains a comma, else whitespace;
  * header: the last ``#`` line before the data, or a first line with a non-numeric token (UZH-FPV
    ``timestamp,tx,ty,tz,...``). Names (``#`` and ``[unit]`` stripped, lower-cased) locate the columns:
    time = first column; position = ``tx ty tz`` (TUM/UZH), ``p_RS_R_x..z`` (EuRoC) or ``x y z``; velocity =
    ``v_RS_R_x..z`` or ``vx vy vz`` when present. Without a header, columns 1-3 are the position (TUM order).
  * time unit: ``[ns]`` / ``[s]`` on the time column wins; EuRoC names imply ns; otherwise ns if the median
    positive time step is > 1e3 (no pose stream is sampled slower than one per 1000 s; ns streams up to 1 MHz have
    steps >= 1e3), else seconds.

Plain track CSV (:func:`load_tracks_csv`, our own format; ``load`` picks it for a ``.csv`` whose header names
``t`` and ``id``): comma-separated, header line required with the columns ``t,id,x,y,z`` (any order; other columns
ignored; ``#`` lines and blank lines skipped). ``t`` seconds (any origin, increasing per id), ``id`` any non-empty
token (one track per id; the same id on separate lines is one track), ``x, y, z`` metres in a z-up world frame
(ENU: x east / y north / z up, or a room frame with z up). Bad input raises :class:`RecordingFormatError` naming
the line and column.

Time handling (all loaders): a timestamp equal to the previous one is dropped (first kept), counted in
``meta["duplicates_dropped"]``; a decreasing timestamp raises :class:`RecordingFormatError`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from swarmrt.frames import ned_to_enu
from swarmrt.trajectory import Trajectory4D

ETH_UCY_FRAME_DT = 0.04  # s per frame number (25 fps video, annotated every 10th frame → 2.5 Hz)
_POS_NAMES = (("tx", "ty", "tz"), ("p_rs_r_x", "p_rs_r_y", "p_rs_r_z"), ("x", "y", "z"))
_VEL_NAMES = (("v_rs_r_x", "v_rs_r_y", "v_rs_r_z"), ("vx", "vy", "vz"))


class RecordingFormatError(ValueError):
    """A recording file is unreadable or malformed; the message names the file and the problem."""


@dataclass
class Recording:
    """Tracks of one recording: ``tracks[agent_id]`` is a Trajectory4D (t [s] absolute, pos [m], world frame).

    ``rate_hz`` is the nominal sample rate (1 / median step; fixed 2.5 for ETH/UCY), None if unknown.
    ``meta`` holds ``source`` (file), ``format``, ``units``, ``frame`` and loader notes.
    """

    name: str
    tracks: dict[str, Trajectory4D]
    rate_hz: float | None = None
    meta: dict = field(default_factory=dict)

    def agents(self) -> list[str]:
        return list(self.tracks)

    @property
    def t_start(self) -> float:
        return min(float(tr.t[0]) for tr in self.tracks.values())

    @property
    def t_end(self) -> float:
        return max(tr.t_end for tr in self.tracks.values())

    @property
    def duration(self) -> float:
        """Seconds from the earliest sample of any agent to the latest."""
        return self.t_end - self.t_start

    def frames(self, rate_hz: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Resample all tracks onto one grid ``t_k = t_start + k / rate_hz`` covering the recording.

        Returns ``(t (K,) [s], pos (K, A, 3) [m])`` with agents in :meth:`agents` order; linear interpolation
        inside each agent's ``[t[0], t[-1]]``, NaN outside it (no extrapolation). Default rate: ``self.rate_hz``.
        """
        rate = rate_hz or self.rate_hz
        if not rate or rate <= 0:
            raise ValueError(f"{self.name}: frames() needs a positive rate_hz")
        dt = 1.0 / rate
        t = self.t_start + dt * np.arange(int(np.floor(self.duration / dt + 1e-6)) + 1)
        out = np.full((t.shape[0], len(self.tracks), 3), np.nan)
        tol = 1e-6 * dt
        for a, tr in enumerate(self.tracks.values()):
            inside = (t >= tr.t[0] - tol) & (t <= tr.t[-1] + tol)
            tk = np.clip(t[inside], tr.t[0], tr.t[-1])
            for c in range(3):
                out[inside, a, c] = np.interp(tk, tr.t, tr.pos[:, c])
        return t, out


def _err(path: Path, msg: str) -> RecordingFormatError:
    return RecordingFormatError(f"{path}: {msg}")


def _meta(path: Path, fmt: str, frame: str, t_unit: str, **notes: object) -> dict:
    units = {"t": t_unit, "pos": "m", "vel": "m/s"}
    return {"source": str(path), "format": fmt, "frame": frame, "units": units, **notes}


def _existing(path: str | Path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    return path


def _rate(t: np.ndarray) -> float | None:
    d = np.diff(t)
    return float(1.0 / np.median(d)) if d.size else None


def _monotonic(path: Path, t: np.ndarray, where: np.ndarray, unit: str = "line") -> tuple[np.ndarray, int]:
    """Keep-mask (T,) dropping repeats of the previous timestamp; raises on non-finite or decreasing time."""
    bad = ~np.isfinite(t)
    if np.any(bad):
        raise _err(path, f"non-finite timestamp at {unit} {where[np.argmax(bad)]}")
    d = np.diff(t)
    if np.any(d < 0):
        k = int(np.argmax(d < 0)) + 1
        raise _err(
            path,
            f"non-increasing timestamps at {unit} {where[k]} ({float(t[k])!r} after {float(t[k - 1])!r})",
        )
    keep = np.r_[True, d > 0]
    return keep, int((~keep).sum())


def _read(path: Path) -> list[str]:
    """The file's lines (RecordingFormatError if it is not readable text)."""
    try:
        return path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise _err(path, f"not a readable text file ({e})") from e


def _table(path: Path) -> tuple[str | None, np.ndarray, np.ndarray, str | None]:
    """Numeric text table → (header line or None, values (N, C), 1-based line numbers (N,), delimiter)."""
    header: str | None = None
    delim: str | None = None
    seen = False  # a non-comment line was read: the delimiter is fixed
    rows: list[list[float]] = []
    lines: list[int] = []
    for n, raw in enumerate(_read(path), 1):
        s = raw.strip()
        if not s:
            continue
        if s.startswith("#"):
            header = s if not rows else header
            continue
        if not seen:
            delim = "," if "," in s else None
        try:
            vals = [float(x) for x in s.split(delim)]
        except ValueError:
            if not seen:  # a bare header line (UZH-FPV ``timestamp,tx,...``)
                header, seen = s, True
                continue
            raise _err(path, f"non-numeric value at line {n}: {s[:80]!r}") from None
        seen = True
        if rows and len(vals) != len(rows[0]):
            raise _err(path, f"line {n} has {len(vals)} columns, expected {len(rows[0])}")
        rows.append(vals)
        lines.append(n)
    if not rows:
        raise _err(path, "empty file (no numeric data rows)")
    return header, np.asarray(rows, dtype=float), np.asarray(lines), delim


def _find(names: list[str], options: tuple[tuple[str, str, str], ...]) -> list[int] | None:
    for opt in options:
        if all(o in names for o in opt):
            return [names.index(o) for o in opt]
    return None


def _pose(path: Path, table: tuple) -> Recording:
    header, a, lines, delim = table
    raw_names = [x.strip() for x in header.lstrip("#").split(delim)] if header else []
    names = [re.sub(r"\[.*?\]", "", x).strip().lower() for x in raw_names]
    if names:
        if len(names) != a.shape[1]:
            raise _err(path, f"header names {len(names)} columns but rows have {a.shape[1]}")
        pos_idx = _find(names, _POS_NAMES)
        if pos_idx is None:
            raise _err(
                path,
                f"missing position column(s): need tx,ty,tz or p_RS_R_x/y/z or x,y,z; header has {names}",
            )
        vel_idx = _find(names, _VEL_NAMES)
    else:
        if a.shape[1] < 4:
            raise _err(path, f"{a.shape[1]} columns, need at least 4 (timestamp x y z)")
        pos_idx, vel_idx = [1, 2, 3], None
    euroc = "p_rs_r_x" in names
    fmt = "euroc" if euroc else ("tum" if delim is None else "pose_csv")
    t_raw = a[:, 0]
    keep, ndup = _monotonic(path, t_raw, lines)
    tname = raw_names[0] if raw_names else ""
    steps = np.diff(t_raw[keep])
    if "[ns]" in tname or euroc:
        ns = True
    elif "[s]" in tname:
        ns = False
    else:
        ns = bool(np.median(steps) > 1e3) if steps.size else bool(abs(t_raw[0]) > 1e12)
    t = t_raw[keep] * (1e-9 if ns else 1.0)
    vel = a[keep][:, vel_idx] if vel_idx else None
    meta = _meta(path, fmt, "as recorded (z up)", "s (file: ns)" if ns else "s", duplicates_dropped=ndup)
    return Recording(path.stem, {path.stem: Trajectory4D(t, a[keep][:, pos_idx], vel)}, _rate(t), meta)


def load_pose_csv(path: str | Path) -> Recording:
    """EuRoC CSV, TUM text or UZH-FPV CSV pose file → one track (id = file stem); see module doc for detection."""
    path = _existing(path)
    return _pose(path, _table(path))


def load_euroc_csv(path: str | Path) -> Recording:
    """EuRoC ground truth (``#timestamp [ns], p_RS_R_x [m], ...``); same parser as :func:`load_pose_csv`."""
    return load_pose_csv(path)


def load_tum(path: str | Path) -> Recording:
    """TUM ``timestamp tx ty tz qx qy qz qw`` (whitespace, ``#`` comments); same parser as :func:`load_pose_csv`."""
    return load_pose_csv(path)


TRACK_COLUMNS = ("t", "id", "x", "y", "z")


def _is_tracks_header(line: str) -> bool:
    names = {x.strip().lower() for x in line.split(",")}
    return {"t", "id"} <= names


def load_tracks_csv(path: str | Path) -> Recording:
    """Plain track CSV ``t,id,x,y,z`` (module doc) -> one track per id (t [s], pos (N, 3) [m], z up)."""
    path = _existing(path)
    body = [
        (n, s.strip()) for n, s in enumerate(_read(path), 1) if s.strip() and not s.strip().startswith("#")
    ]
    if not body:
        raise _err(path, "empty file: need a header line t,id,x,y,z")
    hn, header = body[0]
    names = [x.strip().lower() for x in header.split(",")]
    missing = [c for c in TRACK_COLUMNS if c not in names]
    if missing:
        raise _err(path, f"line {hn}: header {header[:80]!r} lacks column(s) {missing}; need t,id,x,y,z")
    col = {c: names.index(c) for c in TRACK_COLUMNS}
    rows: dict[str, list[tuple[int, list[float]]]] = {}
    for n, s in body[1:]:
        f = [x.strip() for x in s.split(",")]
        if len(f) != len(names):
            raise _err(path, f"line {n} has {len(f)} fields, the header has {len(names)}")
        vals = []
        for c in ("t", "x", "y", "z"):
            try:
                v = float(f[col[c]])
            except ValueError:
                raise _err(
                    path, f"line {n}, column {col[c] + 1} ({c}): not a number: {f[col[c]]!r}"
                ) from None
            if not np.isfinite(v):
                raise _err(path, f"line {n}, column {col[c] + 1} ({c}): non-finite value {f[col[c]]!r}")
            vals.append(v)
        if not f[col["id"]]:
            raise _err(path, f"line {n}, column {col['id'] + 1} (id): empty id")
        rows.setdefault(f[col["id"]], []).append((n, vals))
    if not rows:
        raise _err(path, "no data rows after the header")
    tracks, ndup = {}, 0
    for aid, rs in rows.items():
        a = np.asarray([v for _, v in rs])
        keep, nd = _monotonic(path, a[:, 0], np.asarray([n for n, _ in rs]))
        ndup += nd
        tracks[aid] = Trajectory4D(a[keep, 0], a[keep, 1:4])
    meta = _meta(path, "tracks_csv", "z up (ENU or room frame)", "s", duplicates_dropped=ndup)
    return Recording(path.stem, tracks, _rate(max(tracks.values(), key=lambda tr: len(tr.t)).t), meta)


def _eth_ucy(path: Path, table: tuple, name: str) -> Recording:
    header, a, lines, _ = table
    if header is not None or a.shape[1] != 4:
        raise _err(path, f"ETH/UCY needs 4 numeric columns (frame agent x y), got {a.shape[1]}")
    tracks: dict[str, Trajectory4D] = {}
    ndup = 0
    for aid in np.unique(a[:, 1]):
        m = a[:, 1] == aid
        t = a[m, 0] * ETH_UCY_FRAME_DT
        keep, nd = _monotonic(path, t, lines[m])
        ndup += nd
        pos = np.column_stack([a[m, 2], a[m, 3], np.zeros(m.sum())])[keep]
        tracks[str(int(aid)) if aid == int(aid) else str(aid)] = Trajectory4D(t[keep], pos)
    meta = _meta(path, "eth_ucy", "planar, z = 0", f"s (frame x {ETH_UCY_FRAME_DT})", duplicates_dropped=ndup)
    return Recording(name, tracks, 1.0 / (10 * ETH_UCY_FRAME_DT), meta)


def load_eth_ucy(path: str | Path) -> Recording:
    """ETH/UCY ``frame agent x y`` (tab/space separated, m) → one planar track per agent id; t = frame x 0.04 s."""
    path = _existing(path)
    return _eth_ucy(path, _table(path), path.stem)


def load_eth_ucy_scene(root: str | Path, scene: str, split: str) -> list[Recording]:
    """Every ``root/<scene>/<split>/*.txt`` as one Recording each (sorted by name, named ``scene/split/stem``).

    One Recording per file, not one merged: files are separate recordings whose clocks and agent ids overlap.
    """
    folder = Path(root) / scene / split
    files = sorted(folder.glob("*.txt"))
    if not files:
        raise FileNotFoundError(f"{folder}: no ETH/UCY .txt files")
    return [_eth_ucy(f, _table(f), f"{scene}/{split}/{f.stem}") for f in files]


def load_ulog(path: str | Path, topic: str = "vehicle_local_position") -> Recording:
    """PX4 ULog → ENU track(s) from ``topic`` fields timestamp [µs], x, y, z [m NED] (+ vx, vy, vz [m/s] if present).

    One track per topic instance: id = file stem (instance 0 alone) or ``stem:<multi_id>``. Needs ``pyulog``.
    """
    path = _existing(path)
    try:
        from pyulog import ULog
    except ImportError as e:  # pragma: no cover
        raise ImportError("load_ulog needs pyulog (pip install pyulog)") from e
    try:
        data = sorted(ULog(str(path), [topic]).data_list, key=lambda d: d.multi_id)
    except Exception as e:  # pyulog raises ULogException, struct.error, ... on corrupt files
        raise _err(path, f"not a readable ULog file ({e})") from e
    if not data:
        try:
            topics = sorted({d.name for d in ULog(str(path)).data_list})
        except Exception:
            topics = []
        raise _err(path, f"no topic {topic!r} in ULog; available: {', '.join(topics) or 'none'}")
    tracks: dict[str, Trajectory4D] = {}
    nonfinite = ndup = 0
    for d in data:
        missing = [k for k in ("timestamp", "x", "y", "z") if k not in d.data]
        if missing:
            raise _err(path, f"topic {topic!r} lacks field(s) {missing}; has {sorted(d.data)}")
        t = np.asarray(d.data["timestamp"], dtype=float) * 1e-6
        ned = np.column_stack([d.data[k] for k in "xyz"]).astype(float)
        has_vel = all(k in d.data for k in ("vx", "vy", "vz"))
        vned = np.column_stack([d.data[k] for k in ("vx", "vy", "vz")]).astype(float) if has_vel else None
        ok = np.all(np.isfinite(ned), axis=1)
        nonfinite += int((~ok).sum())
        if not np.any(ok):
            raise _err(path, f"topic {topic!r} instance {d.multi_id} has no finite x/y/z")
        keep, nd = _monotonic(path, t[ok], np.flatnonzero(ok), unit="sample")
        ndup += nd
        sel = np.flatnonzero(ok)[keep]
        vel = ned_to_enu(vned[sel]) if vned is not None else None
        tid = path.stem if len(data) == 1 and d.multi_id == 0 else f"{path.stem}:{d.multi_id}"
        tracks[tid] = Trajectory4D(t[sel], ned_to_enu(ned[sel]), vel)
    meta = _meta(path, "ulog", "ENU (from PX4 NED)", "s (file: µs since boot)", topic=topic)
    meta.update(duplicates_dropped=ndup, nonfinite_dropped=nonfinite)
    first = next(iter(tracks.values()))
    return Recording(path.stem, tracks, _rate(first.t), meta)


def load(path: str | Path) -> Recording:
    """Dispatch on extension / content: ``.ulg`` → ULog; ``.csv`` → track CSV (header with ``t`` and ``id``)
    or pose CSV; ``.txt`` → pose file if it has
    commas or a header, ETH/UCY if it has 4 whitespace columns, TUM if >= 8; anything else → RecordingFormatError."""
    path = _existing(path)
    ext = path.suffix.lower()
    if ext == ".ulg":
        return load_ulog(path)
    if ext == ".csv":
        first = next((x.strip() for x in _read(path) if x.strip() and not x.strip().startswith("#")), "")
        return load_tracks_csv(path) if _is_tracks_header(first) else load_pose_csv(path)
    if ext == ".txt":
        table = _table(path)
        header, a, _, delim = table
        if delim == "," or header is not None or a.shape[1] >= 8:
            return _pose(path, table)
        if a.shape[1] == 4:
            return _eth_ucy(path, table, path.stem)
        raise _err(path, f"{a.shape[1]} whitespace columns: neither ETH/UCY (4) nor TUM (8)")
    raise _err(
        path,
        f"unknown recording format {ext!r} (known: .ulg PX4 ULog, .csv EuRoC/UZH pose, .txt ETH/UCY or TUM)",
    )


def load_swarmrt_dataset(root: str | Path, scenario: str) -> Recording:
    """One scenario of a dataset written by ``swarmrt dataset generate`` (10 Hz frames), as a Recording."""
    from swarmrt.dataformat import Dataset, DatasetError

    try:
        ds = Dataset(root)
        f = ds.frames(scenario)
    except DatasetError as exc:
        raise RecordingFormatError(str(exc)) from None
    tracks = {f"uav{i}": Trajectory4D(f.t, f.pos[:, i], f.vel[:, i]) for i in range(f.pos.shape[1])}
    meta = {
        "source": str(root),
        "format": "swarmrt-dataset",
        "frame": "ENU",
        "units": "s, m, m/s",
        "scenario": scenario,
        "split": f.split.tolist(),
    }
    return Recording(scenario, tracks, float(ds.manifest["frame_rate_hz"]), meta)
