"""The swarmrt dataset on disk: CSV tables plus a JSON manifest, read back with their hashes checked.

Layout of a dataset folder (every file written atomically; ``manifest.json`` is written last, so a folder
without it, or whose hashes do not match it, is incomplete and is refused)::

    manifest.json              schema version, units, rates, seed, per-scenario config, splits, SHA-256s
    <scenario>.frames.csv      10 Hz frames: t, per UAV i: uav{i}_x/y/z, uav{i}_vx/vy/vz, uav{i}_ax/ay/az,
                               then intention (0 steady, 1 accelerating, 2 decelerating), sector (1..8), split
    <scenario>.control.csv     control-rate log (20 Hz), one row per UAV per tick: t, k, uav,
                               px..pz, vx..vz, ax..az (Omega = p, p', p''; as published, so with sensor
                               noise where the scenario has it), ux..uz (u), dx..dz (the true Delta);
                               a = (v_{k+1} - v_k) / dt, so m_bar a = u - Delta + m_bar g row by row
                               when the scenario has no sensor noise

Units: s, m, m/s, m/s^2, N; world frame ENU (z up). ``split`` is ``train``/``val``/``test`` in contiguous time
blocks per scenario; prediction windows must not cross a change of split (see :func:`split_blocks`).
"""

from __future__ import annotations

import csv
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DATASET_SCHEMA = 1
MANIFEST = "manifest.json"
SPLITS = ("train", "val", "test")


class DatasetError(ValueError):
    """A dataset folder that is missing, incomplete or corrupted (the message names the file)."""


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class Frames:
    """10 Hz frames of one scenario: t (K,), pos/vel/acc (K, M, 3), intention (K,), sector (K,), split (K,) str."""

    scenario: str
    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    intention: np.ndarray
    sector: np.ndarray
    split: np.ndarray


@dataclass
class ControlLog:
    """Control-rate log of one scenario: t (K,), k (K,), uav (K,), omega (K, 9) = (p, v, a), u (K, 3),
    delta (K, 3) [N]: the true residual with ``m_bar a = u - delta + m_bar g`` over the tick."""

    scenario: str
    t: np.ndarray
    k: np.ndarray
    uav: np.ndarray
    omega: np.ndarray
    u: np.ndarray
    delta: np.ndarray


def frame_columns(n_uav: int) -> list[str]:
    cols = ["t"]
    for i in range(n_uav):
        cols += [f"uav{i}_{q}" for q in ("x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")]
    return cols + ["intention", "sector", "split"]


CONTROL_COLUMNS = [
    "t",
    "k",
    "uav",
    "px",
    "py",
    "pz",
    "vx",
    "vy",
    "vz",
    "ax",
    "ay",
    "az",
    "ux",
    "uy",
    "uz",
    "dx",
    "dy",
    "dz",
]


def split_blocks(split: np.ndarray) -> list[tuple[str, int, int]]:
    """Contiguous runs ``(name, start, stop)`` of equal split labels; windows live inside one run."""
    out, start = [], 0
    for i in range(1, len(split) + 1):
        if i == len(split) or split[i] != split[start]:
            out.append((str(split[start]), start, i))
            start = i
    return out


class Dataset:
    """A verified dataset folder. ``Dataset(path)`` raises :class:`DatasetError` when incomplete or corrupt."""

    def __init__(self, root: str | Path, verify: bool = True) -> None:
        self.root = Path(root)
        mpath = self.root / MANIFEST
        if not mpath.is_file():
            raise DatasetError(
                f"{mpath}: no manifest: not a swarmrt dataset, or its generation did not finish"
            )
        try:
            self.manifest = json.loads(mpath.read_text())
        except json.JSONDecodeError as exc:
            raise DatasetError(f"{mpath}: not valid JSON: {exc}") from None
        if self.manifest.get("schema_version") != DATASET_SCHEMA:
            raise DatasetError(
                f"{mpath}: schema_version {self.manifest.get('schema_version')!r}, "
                f"this swarmrt reads {DATASET_SCHEMA}"
            )
        if verify:
            for name, sc in self.manifest["scenarios"].items():
                for kind, f in sc["files"].items():
                    p = self.root / f["path"]
                    if not p.is_file():
                        raise DatasetError(f"{p}: missing ({name} {kind})")
                    if sha256(p) != f["sha256"]:
                        raise DatasetError(
                            f"{p}: SHA-256 does not match the manifest (modified or truncated)"
                        )

    @property
    def scenarios(self) -> list[str]:
        return list(self.manifest["scenarios"])

    def _path(self, scenario: str, kind: str) -> Path:
        if scenario not in self.manifest["scenarios"]:
            raise DatasetError(f"{self.root}: no scenario {scenario!r}; it has {', '.join(self.scenarios)}")
        return self.root / self.manifest["scenarios"][scenario]["files"][kind]["path"]

    def frames(self, scenario: str) -> Frames:
        path = self._path(scenario, "frames")
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
        header, body = rows[0], rows[1:]
        n_uav = (len(header) - 4) // 9
        num = np.array([r[:-1] for r in body], dtype=float)
        split = np.array([r[-1] for r in body])
        per = num[:, 1 : 1 + 9 * n_uav].reshape(len(body), n_uav, 9)
        return Frames(
            scenario,
            num[:, 0],
            per[..., 0:3],
            per[..., 3:6],
            per[..., 6:9],
            num[:, -2].astype(int),
            num[:, -1].astype(int),
            split,
        )

    def control(self, scenario: str) -> ControlLog:
        a = np.loadtxt(self._path(scenario, "control"), delimiter=",", skiprows=1, ndmin=2)
        return ControlLog(
            scenario, a[:, 0], a[:, 1].astype(int), a[:, 2].astype(int), a[:, 3:12], a[:, 12:15], a[:, 15:18]
        )
