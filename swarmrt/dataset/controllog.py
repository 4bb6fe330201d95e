"""The control-log CSV: a recording format for residual dynamics that anyone can fill (docs/RESIDUAL.md,
"Real residuals: the control-log format"), its reader and writer
(the exporter of swarmrt datasets is :mod:`swarmrt.dataset.controllog_export`).

One file is one recording; one row is one control tick of one vehicle. Comma-separated, ``#`` lines and blank
lines skipped, the first other line is the header (required; column names case-insensitive, any order, unknown
columns ignored). All SI, world frame ENU (x east, y north, z up):

* required: ``t`` [s] (any origin, increasing per vehicle, ticks ``dt`` apart; a larger step is a gap that no
  window crosses), ``id`` (any non-empty token: one vehicle per id), ``px py pz`` [m], ``vx vy vz`` [m/s],
  ``ax ay az`` [m/s^2] (the mean acceleration over the tick, ``(v_{k+1} - v_k) / dt``), ``ux uy uz`` [N] (the
  collective thrust vector in the world frame; gravity is *not* in u: hover is u = (0, 0, m_bar g0));
* optional: ``dx dy dz`` [N], the measured residual with ``m_bar a = u - Delta + m_bar g``; if absent it is
  formed as ``Delta = u + m_bar g - m_bar a`` (g = (0, 0, -g0)) with the ``mass`` column [kg] (m_bar, per row)
  or the reader's ``mass=`` argument (``--mass``);
* optional attitude, read and checked but not used by the residual models: ``qw qx qy qz`` (body FLU -> ENU,
  normalised to 1e-3) or ``roll pitch yaw`` [rad].

Bad input raises :class:`ControlLogError` naming the file, the line and the column.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmrt.dataformat import ControlLog
from swarmrt.dynamics import observed_residual

REQUIRED = ("t", "id", "px", "py", "pz", "vx", "vy", "vz", "ax", "ay", "az", "ux", "uy", "uz")
DELTA, QUAT, RPY = ("dx", "dy", "dz"), ("qw", "qx", "qy", "qz"), ("roll", "pitch", "yaw")
SUFFIX = ".controllog.csv"  # the exporter's file names; the reader takes any .csv whose header has these
G0 = 9.81


class ControlLogError(ValueError):
    """A control-log file or ULog that cannot be read as residual data; the message names file, line, column."""


def is_controllog_header(line: str) -> bool:
    """True if a CSV header line names every required control-log column."""
    return set(REQUIRED) <= {x.strip().lower() for x in line.split(",")}


def _err(path: Path, msg: str) -> ControlLogError:
    return ControlLogError(f"{path}: {msg}")


def _numbers(path: Path, body: list, names: list[str], cols: list[str]) -> np.ndarray:
    """(N, len(cols)) floats of the named columns; errors name line, column number and name."""
    idx = [names.index(c) for c in cols]
    out = np.empty((len(body), len(cols)))
    for r, (n, f) in enumerate(body):
        for j, (c, i) in enumerate(zip(cols, idx, strict=True)):
            try:
                v = float(f[i])
            except ValueError:
                raise _err(path, f"line {n}, column {i + 1} ({c}): not a number: {f[i]!r}") from None
            if not np.isfinite(v):
                raise _err(path, f"line {n}, column {i + 1} ({c}): non-finite value {f[i]!r}")
            out[r, j] = v
    return out


def _tick_index(path: Path, t: np.ndarray, lines: np.ndarray, dt: float | None) -> tuple[np.ndarray, float]:
    """Tick numbers k (N,) of one vehicle's times t (N,) [s] on a grid of step dt (median step if None)."""
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0)) + 1
        raise _err(
            path,
            f"line {lines[i]}, column t: time {float(t[i])!r} does not increase (previous {float(t[i - 1])!r})",
        )
    if dt is None:
        dt = float(np.median(d)) if d.size else 0.05
    k = np.rint((t - t[0]) / dt).astype(int)
    off = np.abs(t - t[0] - k * dt) > 0.1 * dt
    if np.any(off):
        i = int(np.argmax(off))
        raise _err(
            path,
            f"line {lines[i]}, column t: {float(t[i])!r} is not on the {dt:g} s tick grid from {float(t[0])!r}",
        )
    if np.any(np.diff(k) < 1):
        i = int(np.argmax(np.diff(k) < 1)) + 1
        raise _err(path, f"line {lines[i]}, column t: two rows fall on the same {dt:g} s tick")
    return k, dt


def read_controllog(
    path: str | Path, mass: float | None = None, dt: float | None = None, g0: float = G0
) -> ControlLog:
    """One control-log CSV -> :class:`~swarmrt.dataformat.ControlLog` (rows sorted by vehicle, then time;
    ``uav`` = 0, 1, ... in order of first appearance of each id, ``k`` the tick number from ``t``, ``scenario``
    the file's stem). ``dt`` [s]: the expected tick (each vehicle's median step if None; a vehicle off that
    grid is refused). ``mass`` [kg] is used only when the file has no ``dx..dz`` and no ``mass`` column.
    ``meta`` (attribute added to the returned log): ids, dt, delta_source, attitude columns."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such file")
    try:
        text = path.read_text().splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise _err(path, f"not a readable text file ({e})") from e
    rows = [(n, s.strip()) for n, s in enumerate(text, 1) if s.strip() and not s.strip().startswith("#")]
    if not rows:
        raise _err(path, f"empty file: need a header line with {','.join(REQUIRED)}")
    hn, header = rows[0]
    names = [x.strip().lower() for x in header.split(",")]
    missing = [c for c in REQUIRED if c not in names]
    if missing:
        raise _err(path, f"line {hn}: header lacks column(s) {missing}; required: {','.join(REQUIRED)}")
    for group in (DELTA, QUAT, RPY):
        have = [c for c in group if c in names]
        if have and len(have) != len(group):
            raise _err(path, f"line {hn}: header has {have} but not all of {list(group)}")
    body = []
    for n, s in rows[1:]:
        f = [x.strip() for x in s.split(",")]
        if len(f) != len(names):
            raise _err(path, f"line {n} has {len(f)} fields, the header has {len(names)}")
        if not f[names.index("id")]:
            raise _err(path, f"line {n}, column {names.index('id') + 1} (id): empty id")
        body.append((n, f))
    if not body:
        raise _err(path, "no data rows after the header")
    num = _numbers(path, body, names, [c for c in REQUIRED if c != "id"])
    lines = np.array([n for n, _ in body])
    if "qw" in names:
        q = _numbers(path, body, names, list(QUAT))
        bad = np.abs(np.linalg.norm(q, axis=1) - 1.0) > 1e-3
        if np.any(bad):
            raise _err(path, f"line {lines[np.argmax(bad)]}, columns qw..qz: quaternion norm is not 1")
    elif "roll" in names:
        _numbers(path, body, names, list(RPY))
    if "dx" in names:
        delta, source = _numbers(path, body, names, list(DELTA)), "measured (dx, dy, dz columns)"
    else:
        if "mass" in names:
            m = _numbers(path, body, names, ["mass"])[:, 0]
            source = "u + m g - m a, mass column"
        elif mass is not None:
            m, source = np.full(len(body), float(mass)), f"u + m g - m a, mass {float(mass):g} kg (argument)"
        else:
            raise _err(
                path, "no dx,dy,dz columns: give a mass column or --mass to form Delta = u + m g - m a"
            )
        if np.any(m <= 0):
            raise _err(path, f"line {lines[np.argmax(m <= 0)]}, column mass: must be > 0")
        # per-row mass: Delta / m = u / m + g - a
        delta = observed_residual(num[:, 10:13] / m[:, None], num[:, 7:10], 1.0, g0) * m[:, None]
    ids_raw = [f[names.index("id")] for _, f in body]
    ids = list(dict.fromkeys(ids_raw))
    uav = np.array([ids.index(i) for i in ids_raw])
    order = np.argsort(uav, kind="stable")  # file order within a vehicle: time must increase in it
    k = np.empty(len(body), int)
    dts = []
    for i in range(len(ids)):
        sel = order[uav[order] == i]
        k[sel], step = _tick_index(path, num[sel, 0], lines[sel], dt)
        dts.append(step)
    if dt is None and len(dts) > 1 and max(dts) - min(dts) > 1e-3 * min(dts):
        raise _err(path, f"vehicles have different tick periods {sorted(set(dts))} s; pass dt=")
    log = ControlLog(
        path.name[: -len(SUFFIX)] if path.name.endswith(SUFFIX) else path.stem,
        num[order, 0],
        k[order],
        uav[order],
        num[order, 1:10],
        num[order, 10:13],
        delta[order],
    )
    log.meta = {"source": str(path), "ids": ids, "dt": dts[0], "delta_source": source, "rows": len(body)}
    return log


def controllog_text(log: ControlLog, ids: list[str] | None = None, mass: float | None = None) -> str:
    """CSV text of a ControlLog (float repr: reading it back gives the same float64 bits)."""
    ids = ids or [f"uav{i}" for i in range(int(log.uav.max()) + 1)]
    cols = [*REQUIRED, *DELTA] + (["mass"] if mass is not None else [])
    out = [",".join(cols)]
    tail = [] if mass is None else [repr(float(mass))]
    for r in range(len(log.t)):
        vals = [log.t[r], *log.omega[r], *log.u[r], *log.delta[r]]
        f = [repr(float(x)) for x in vals]
        out.append(",".join([f[0], ids[int(log.uav[r])], *f[1:], *tail]))
    return "\n".join(out) + "\n"
