"""Residual training/eval windows from the dataset's control log and from in-process run arrays; force RMSE.

Shapes follow :mod:`swarmrt.residual.base` (all SI, world frame ENU, rows are control ticks ``dt`` apart):
a window at tick t of one UAV is ``hist`` (H, 15) = rows t-H .. t-1 of (p, v, a, u, Delta), ``plan`` (T, 6) =
the logged (p, v) of ticks t .. t+T-1, ``target`` (T, 3) = the logged Delta of ticks t .. t+T-1 [N], with
``a_k = (v_{k+1} - v_k) / dt`` and ``Delta_k = u_k + m_bar g - m_bar a_k`` (:mod:`sim.world`, :mod:`swarmrt.dynamics`).

Windows never cross a UAV boundary, a gap in the tick counter ``k``, or a change of split: the dataset's split
labels live on the 10 Hz frames, and control tick at time t takes the label of the last frame at or before t
(frame k covers [t_k, t_{k+1})), so every window sits inside one contiguous train/val/test time block.
The run-time condition of one agent is built the same way by ``agents.residual_feed.ResidualFeed``.

Recordings (control-log CSVs, PX4 ULogs; docs/RESIDUAL.md "Real residuals") are read by
:func:`logs_from_recordings` and windowed by :func:`windows_from_logs` (each vehicle's ticks split 70/15/15 in
time); :func:`windows_from_any` takes either a dataset folder or a recording file/folder.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from swarmrt.dataformat import SPLITS, ControlLog, Dataset
from swarmrt.dynamics import mean_acceleration, observed_residual
from swarmrt.residual.base import N_HIST, N_PLAN
from swarmrt.residual.learned import ResidualWindows


def _check_counts(history: int, horizon: int, stride: int) -> None:
    if int(history) < 0 or int(horizon) < 1 or int(stride) < 1:
        raise ValueError(f"need history >= 0, horizon >= 1, stride >= 1; got {history}, {horizon}, {stride}")


def empty_windows(history: int, horizon: int) -> ResidualWindows:
    return ResidualWindows(
        np.zeros((0, history, N_HIST)),
        np.zeros((0, horizon, N_PLAN)),
        np.zeros((0, horizon, 3)),
        np.zeros(0, str),
    )


def concat_windows(parts: list[ResidualWindows], history: int, horizon: int) -> ResidualWindows:
    """Concatenate along the batch axis (an empty list gives empty windows of the right shapes)."""
    parts = [p for p in parts if len(p)]
    if not parts:
        return empty_windows(history, horizon)
    return ResidualWindows(
        *(np.concatenate([getattr(p, f) for p in parts]) for f in ("hist", "plan", "target", "source"))
    )


def windows_from_track(
    feat: np.ndarray, history: int, horizon: int, stride: int = 1, source: str = ""
) -> ResidualWindows:
    """All windows of ONE contiguous track ``feat`` (K, 15) = (p, v, a, u, Delta) per tick: windows at ticks
    t = H, H + stride, ... with t + T <= K."""
    _check_counts(history, horizon, stride)
    feat = np.asarray(feat, dtype=np.float64)
    if feat.ndim != 2 or feat.shape[1] != N_HIST:
        raise ValueError(f"track features must be (K, {N_HIST}), got {feat.shape}")
    H, T = int(history), int(horizon)
    ts = np.arange(H, feat.shape[0] - T + 1, stride)
    if not len(ts):
        return empty_windows(H, T)
    hist = feat[ts[:, None] + np.arange(-H, 0)[None]] if H else np.zeros((len(ts), 0, N_HIST))
    fut = feat[ts[:, None] + np.arange(T)[None]]
    return ResidualWindows(hist, fut[..., :N_PLAN].copy(), fut[..., 12:15].copy(), np.full(len(ts), source))


def tick_splits(t: np.ndarray, frame_t: np.ndarray, frame_split: np.ndarray) -> np.ndarray:
    """Split label (K,) of each control tick time t (K,) [s]: the label of the last frame at or before t."""
    frame_t = np.asarray(frame_t, dtype=np.float64)
    idx = np.searchsorted(frame_t, np.asarray(t, dtype=np.float64) + 1e-9, side="right") - 1
    return np.asarray(frame_split)[np.clip(idx, 0, len(frame_t) - 1)]


def windows_from_control_log(
    log: ControlLog, history: int, horizon: int, stride: int = 1, split: str | None = None, frames=None
) -> ResidualWindows:
    """Windows of one scenario's control log. ``split`` keeps only windows inside that split's blocks (needs
    ``frames``: the scenario's :class:`swarmrt.dataformat.Frames`, or anything with ``t`` (F,) and ``split``
    (F,)); with ``frames`` and ``split=None`` all splits are used, still never crossing a change of label."""
    _check_counts(history, horizon, stride)
    if split is not None and split not in SPLITS:
        raise ValueError(f"split must be one of {SPLITS} or None, got {split!r}")
    if split is not None and frames is None:
        raise ValueError("windows_from_control_log: split labels live on the frames; pass frames=")
    labels = tick_splits(log.t, frames.t, frames.split) if frames is not None else np.full(len(log.t), "all")
    feat = np.concatenate([log.omega, log.u, log.delta], axis=1)
    parts = []
    for uav in np.unique(log.uav):
        rows = np.flatnonzero(log.uav == uav)
        rows = rows[np.argsort(log.k[rows], kind="stable")]
        k, lab = log.k[rows], labels[rows]
        cut = np.flatnonzero((np.diff(k) != 1) | (lab[1:] != lab[:-1])) + 1
        for seg in np.split(rows, cut):
            if len(seg) and (split is None or labels[seg[0]] == split):
                parts.append(windows_from_track(feat[seg], history, horizon, stride, log.scenario))
    return concat_windows(parts, history, horizon)


def windows_from_dataset(
    path: str | Path,
    history: int,
    horizon: int,
    split: str | None = "train",
    scenarios: list[str] | None = None,
    stride: int = 1,
) -> ResidualWindows:
    """Windows of a swarmrt dataset folder (all scenarios by default); ``source`` is the scenario name."""
    ds = Dataset(path)
    names = scenarios or ds.scenarios
    parts = [
        windows_from_control_log(ds.control(s), history, horizon, stride, split, ds.frames(s)) for s in names
    ]
    return concat_windows(parts, history, horizon)


def dataset_hash(path: str | Path, scenarios: list[str] | None = None) -> str:
    """The manifest's content SHA-256 (over every file's hash), with ``:scenario,...`` appended for a subset."""
    ds = Dataset(path, verify=False)
    h = str(ds.manifest.get("content_sha256"))
    if scenarios and list(scenarios) != ds.scenarios:
        h += ":" + ",".join(scenarios)
    return h


def track_features(
    pos: np.ndarray,
    vel: np.ndarray,
    force: np.ndarray,
    residual: np.ndarray | None,
    dt: float,
    m_bar: float,
    g: float | np.ndarray,
) -> np.ndarray:
    """Per-tick features (K-1, ..., 15) of arrays (K, ..., 3): the last tick is dropped (its a needs v_{K}).
    ``residual`` None: ``Delta_k = u_k + m_bar g - m_bar a_k``. ``g`` is g0 [m/s^2] (gravity (0, 0, -g0)) or a
    gravity vector (3,)."""
    pos, vel, force = (np.asarray(x, dtype=np.float64) for x in (pos, vel, force))
    if pos.shape != vel.shape or pos.shape != force.shape or pos.shape[-1] != 3 or pos.shape[0] < 2:
        raise ValueError(
            f"pos, vel, force must be equal (K >= 2, ..., 3) arrays, got {pos.shape}, {vel.shape}, {force.shape}"
        )
    acc = mean_acceleration(vel[:-1], vel[1:], dt)
    u = force[:-1]
    if residual is None:
        delta = observed_residual(u, acc, m_bar, g)
    else:
        residual = np.asarray(residual, dtype=np.float64)
        if residual.shape != pos.shape:
            raise ValueError(f"residual must have the shape of pos {pos.shape}, got {residual.shape}")
        delta = residual[:-1]
    return np.concatenate([pos[:-1], vel[:-1], acc, u, delta], axis=-1)


def windows_from_arrays(
    pos: np.ndarray,
    vel: np.ndarray,
    force: np.ndarray,
    residual: np.ndarray | None,
    dt: float,
    m_bar: float,
    g: float | np.ndarray,
    history: int,
    horizon: int,
    stride: int = 1,
    source: str = "run",
) -> ResidualWindows:
    """Windows of an in-process run record: pos, vel (K, M, 3) [m, m/s], force u (K, M, 3) [N] applied over
    tick k, residual (K, M, 3) [N] the true Delta over tick k (e.g. ``RunRecord.residual``) or None to compute
    it from u + m_bar g - m_bar a. Ticks 0 .. K-2 are used (a_{K-1} is unknown); windows per UAV, UAV-major."""
    f = track_features(pos, vel, force, residual, dt, m_bar, g)
    if f.ndim != 3:
        raise ValueError(f"windows_from_arrays expects (K, M, 3) arrays, got {np.shape(pos)}")
    parts = [windows_from_track(f[:, i], history, horizon, stride, source) for i in range(f.shape[1])]
    return concat_windows(parts, history, horizon)


def rmse(pred: np.ndarray, target: np.ndarray) -> dict:
    """Force-prediction error [N] of pred vs target (B, T, 3): ``rmse`` = sqrt(mean over windows and ticks of
    ||Delta-hat - Delta||^2) (vector RMSE), ``rmse_axis`` (3,) the per-axis RMSE, ``rmse_step`` (T,) per tick."""
    e2 = (np.asarray(pred, dtype=np.float64) - np.asarray(target, dtype=np.float64)) ** 2
    if not e2.size:
        return {"rmse": float("nan"), "rmse_axis": [float("nan")] * 3, "rmse_step": []}
    return {
        "rmse": float(np.sqrt(e2.sum(-1).mean())),
        "rmse_axis": np.sqrt(e2.mean((0, 1))).tolist(),
        "rmse_step": np.sqrt(e2.sum(-1).mean(0)).tolist(),
    }


def forecast_windows(model, w: ResidualWindows, batch: int = 4096) -> tuple[np.ndarray, np.ndarray]:
    """``model.forecast`` over all windows in batches -> mean, std (B, T, 3) [N]."""
    outs = [model.forecast(w.hist[i : i + batch], w.plan[i : i + batch]) for i in range(0, len(w), batch)]
    if not outs:
        z = np.zeros((0, w.plan.shape[1], 3))
        return z, z.copy()
    return np.concatenate([o[0] for o in outs]), np.concatenate([o[1] for o in outs])


def reference_rmse(w: ResidualWindows) -> dict:
    """Reference errors [N]: ``zero`` (Delta-hat = 0), ``hold_last`` (the last observed Delta held over T;
    needs H >= 1) and, when the windows hold its history, ``dob`` (the default low-pass observer,
    :mod:`swarmrt.residual.observer`), as :func:`rmse` dicts."""
    from swarmrt.residual.observer import DOBResidual

    out = {"zero": rmse(np.zeros_like(w.target), w.target)}
    if w.hist.shape[1]:
        out["hold_last"] = rmse(np.broadcast_to(w.hist[:, -1:, 12:15], w.target.shape), w.target)
    dob = DOBResidual(w.target.shape[1])
    if w.hist.shape[1] >= dob.history:
        out["dob"] = rmse(np.broadcast_to(dob.estimate(w.hist)[:, None], w.target.shape), w.target)
    return out


# --- recordings: control-log CSV files and PX4 ULogs (docs/RESIDUAL.md, "Real residuals") -------------------

RECORDING_SPLITS = (0.70, 0.15, 0.15)  # time fractions train / val / test of each recording, as the dataset


def is_recording_dir(path: str | Path) -> bool:
    """True for a folder (or file) of recordings rather than a swarmrt dataset (which has a manifest)."""
    path = Path(path)
    return path.is_file() or not (path / "manifest.json").is_file()


def recording_files(path: str | Path) -> list[Path]:
    """The recordings of ``path``: itself if a file, else its ``*.csv`` and ``*.ulg`` files, sorted."""
    path = Path(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise FileNotFoundError(f"{path}: no such file or folder")
    files = sorted(p for p in path.iterdir() if p.suffix.lower() in (".csv", ".ulg") and p.is_file())
    if not files:
        raise ValueError(f"{path}: no .csv control logs or .ulg files (and no manifest.json)")
    return files


def logs_from_recordings(
    path: str | Path, mass: float | None = None, dt: float = 0.05, ulog_ticks: str = "airborne"
) -> list[ControlLog]:
    """ControlLogs (each with ``.meta``) of a recording file or folder: control-log CSVs
    (:mod:`swarmrt.dataset.controllog`) and PX4 ULogs (:mod:`swarmrt.dataset.ulog_residual`, needs ``mass``)."""
    from swarmrt.dataset.controllog import read_controllog
    from swarmrt.dataset.ulog_residual import read_ulog_residual

    logs = []
    for f in recording_files(path):
        if f.suffix.lower() == ".ulg":
            if mass is None:
                raise ValueError(f"{f}: a ULog needs the vehicle's mass m_bar (--mass KG) to form Delta")
            logs.append(read_ulog_residual(f, mass, dt, ulog_ticks))
        else:
            logs.append(read_controllog(f, mass, dt))
    return logs


def windows_from_logs(
    logs: list[ControlLog], history: int, horizon: int, split: str | None = None, stride: int = 1
) -> ResidualWindows:
    """Windows of recording logs (all of them for ``split`` None); ``split`` keeps each vehicle's first 70 % of ticks (train), the next 15 %
    (val) or the last 15 % (test) by tick number, never crossing a gap or a change of split."""
    from types import SimpleNamespace

    if split is None:  # no labels: windows cut only at vehicle changes and gaps
        parts = [windows_from_control_log(lg, history, horizon, stride) for lg in logs]
        return concat_windows(parts, history, horizon)
    parts = []
    for log in logs:
        lab = np.empty(len(log.k), dtype=object)
        for uav in np.unique(log.uav):
            rows = np.flatnonzero(log.uav == uav)
            k = log.k[rows] - log.k[rows].min()
            n = log.k[rows].max() - log.k[rows].min() + 1
            a, b = round(RECORDING_SPLITS[0] * n), round((RECORDING_SPLITS[0] + RECORDING_SPLITS[1]) * n)
            lab[rows] = np.where(k < a, "train", np.where(k < b, "val", "test"))
        # each row is its own "frame" (t = row number), so every tick carries its own label
        rowt = np.arange(len(log.k), dtype=float)
        relog = ControlLog(log.scenario, rowt, log.k, log.uav, log.omega, log.u, log.delta)
        parts.append(
            windows_from_control_log(
                relog, history, horizon, stride, split, SimpleNamespace(t=rowt, split=lab)
            )
        )
    return concat_windows(parts, history, horizon)


def windows_from_any(
    path: str | Path,
    history: int,
    horizon: int,
    split: str | None = "train",
    scenarios: list[str] | None = None,
    stride: int = 1,
    mass: float | None = None,
) -> ResidualWindows:
    """:func:`windows_from_dataset` for a swarmrt dataset folder, :func:`windows_from_logs` of
    :func:`logs_from_recordings` for a recording file or folder (``scenarios`` then selects file stems)."""
    if not is_recording_dir(path):
        return windows_from_dataset(path, history, horizon, split, scenarios, stride)
    logs = [lg for lg in logs_from_recordings(path, mass) if not scenarios or lg.scenario in scenarios]
    return windows_from_logs(logs, history, horizon, split, stride)


def data_hash(path: str | Path, scenarios: list[str] | None = None) -> str:
    """:func:`dataset_hash` for a dataset; for recordings the SHA-256 over the files' SHA-256s."""
    import hashlib

    from swarmrt.dataformat import sha256

    if not is_recording_dir(path):
        return dataset_hash(path, scenarios)
    files = [f for f in recording_files(path) if not scenarios or f.stem.split(".")[0] in scenarios]
    return hashlib.sha256("".join(sha256(f) for f in files).encode()).hexdigest()
