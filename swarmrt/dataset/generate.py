"""``swarmrt dataset generate``: fly the six paper scenarios in closed loop and write the dataset.

Each scenario runs the in-process runner (:func:`swarmrt.run.inprocess.run_inprocess`: the same Simulator and
DroneAgent classes as the processes, nominal DNMPC, zero residual) for ``frames / 10 Hz`` seconds. The
20 Hz record becomes (a) 10 Hz frames (:func:`swarmrt.dataset.paper.record_frames`: every second control
tick, accelerations from the change of velocity over the control period) annotated with the formation
centroid's speed intention and target sector (:mod:`swarmrt.dataset.annotate`), and (b) the
control-rate log (Omega = p, v, a; u; the true residual Delta from the simulator). Splits are contiguous
time blocks per scenario: the first 70 % of frames train, the next 15 % val, the last 15 % test.
Scenarios run in parallel processes (spawned, ``--jobs``). Files are written atomically and the manifest
last, with SHA-256 hashes of every file and a content hash over them.
"""

from __future__ import annotations

import csv
import hashlib
import io
import multiprocessing
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from swarmrt.dataformat import CONTROL_COLUMNS, DATASET_SCHEMA, MANIFEST, frame_columns, sha256
from swarmrt.dynamics import mean_acceleration
from swarmrt.fileio import atomic_write_json, atomic_write_text

FRAME_RATE_HZ = 10.0
SPLIT_FRACTIONS = (0.70, 0.15, 0.15)


def split_labels(n: int) -> np.ndarray:
    """(n,) train/val/test labels in contiguous blocks of SPLIT_FRACTIONS."""
    a = int(round(SPLIT_FRACTIONS[0] * n))
    b = int(round((SPLIT_FRACTIONS[0] + SPLIT_FRACTIONS[1]) * n))
    out = np.empty(n, dtype=object)
    out[:a], out[a:b], out[b:] = "train", "val", "test"
    return out


def _csv_text(header: list[str], rows) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return buf.getvalue()


def generate_scenario(name: str, seed: int, out: str, max_frames: int | None = None) -> dict:
    """Runs scenario ``name`` and writes its two CSV files; returns its manifest entry. ``max_frames``
    shortens the flight (tests and quick looks); the manifest records the frames actually written."""
    from swarmrt.config import dump_config
    from swarmrt.dataset.annotate import swarm_annotations
    from swarmrt.dataset.paper import PAPER_TABLE, paper_scenario_config, record_frames
    from swarmrt.run.inprocess import run_inprocess

    out_dir = Path(out)
    n_frames = int(PAPER_TABLE[name]["frames"])
    if max_frames is not None:
        n_frames = min(n_frames, int(max_frames))
    cfg = paper_scenario_config(name, seed, frames=n_frames)
    wall = time.perf_counter()
    rec = run_inprocess(cfg)
    dt = cfg.nmpc.dt
    fr = record_frames(rec, FRAME_RATE_HZ, n_frames)
    ft, fp, fv, fa = fr.t, fr.pos, fr.vel, fr.acc
    intention, sector = swarm_annotations(fp, fv, FRAME_RATE_HZ)
    split = split_labels(len(ft))
    M = fp.shape[1]
    per = np.concatenate([fp, fv, fa], axis=2)  # (K, M, 9) as x y z vx vy vz ax ay az
    frame_rows = (
        [repr(float(ft[k]))]
        + [repr(float(v)) for v in per[k].ravel()]
        + [str(int(intention[k])), str(int(sector[k])), split[k]]
        for k in range(len(ft))
    )
    f_path = out_dir / f"{name}.frames.csv"
    atomic_write_text(f_path, _csv_text(frame_columns(M), frame_rows))
    # control-rate log: mean acceleration over each tick and the simulator's Delta for the same tick; the
    # last tick is left out (its end velocity is not in the record)
    acc = mean_acceleration(rec.vel[:-1], rec.vel[1:], dt)
    K = min(len(rec.t) - 1, int(round(n_frames / (FRAME_RATE_HZ * dt))))
    ctrl_rows = (
        [repr(float(rec.t[k])), str(k), str(i)]
        + [
            repr(float(v))
            for v in (*rec.pos[k, i], *rec.vel[k, i], *acc[k, i], *rec.force[k, i], *rec.residual[k, i])
        ]
        for k in range(K)
        for i in range(M)
    )
    c_path = out_dir / f"{name}.control.csv"
    atomic_write_text(c_path, _csv_text(CONTROL_COLUMNS, ctrl_rows))
    blocks = {
        s: [int(np.argmax(split == s)), int(len(split) - np.argmax(split[::-1] == s))]
        for s in ("train", "val", "test")
    }
    return {
        "frames": int(len(ft)),
        "uavs": M,
        "control_ticks": K,
        "wall_s": time.perf_counter() - wall,
        "files": {
            "frames": {"path": f_path.name, "sha256": sha256(f_path), "rows": int(len(ft))},
            "control": {"path": c_path.name, "sha256": sha256(c_path), "rows": int(K * M)},
        },
        "splits": blocks,
        "config": dump_config(cfg),
        "solver_fallback_ticks": int(np.sum(rec.status != "ok")),
    }


def generate(
    out: Path, seed: int = 0, scenarios: list[str] | None = None, jobs: int = 2, max_frames: int | None = None
) -> dict:
    from tqdm import tqdm

    from swarmrt.dataset.annotate import Intention
    from swarmrt.dataset.paper import PAPER_TABLE

    names = scenarios or list(PAPER_TABLE)
    unknown = [n for n in names if n not in PAPER_TABLE]
    if unknown:
        raise ValueError(f"unknown scenario(s) {unknown}; known: {', '.join(PAPER_TABLE)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / MANIFEST).unlink(missing_ok=True)  # a half-rewritten folder must not pass for complete
    entries: dict[str, dict] = {}
    if jobs <= 1 or len(names) == 1:
        for n in tqdm(names, desc="dataset", unit="scenario", file=sys.stderr):
            entries[n] = generate_scenario(n, seed, str(out), max_frames)
    else:  # spawned workers (never fork a process that may hold zenoh or torch state)
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
            futs = {pool.submit(generate_scenario, n, seed, str(out), max_frames): n for n in names}
            for fut in tqdm(futs, desc="dataset", unit="scenario", file=sys.stderr):
                entries[futs[fut]] = fut.result()
    content = hashlib.sha256(
        "".join(entries[n]["files"][k]["sha256"] for n in names for k in ("frames", "control")).encode()
    ).hexdigest()
    manifest = {
        "schema_version": DATASET_SCHEMA,
        "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        "seed": seed,
        "frame_rate_hz": FRAME_RATE_HZ,
        "control_rate_hz": None,
        "split_fractions": list(SPLIT_FRACTIONS),
        "units": {"t": "s", "pos": "m", "vel": "m/s", "acc": "m/s^2", "u": "N", "delta": "N", "frame": "ENU"},
        "intention_codes": {i.name.lower(): int(i) for i in Intention},
        "sector_definition": "see swarmrt.dataset.annotate",
        "scenarios": {n: entries[n] for n in names},
        "content_sha256": content,
        "max_frames": max_frames,
        "generator": "swarmrt dataset generate (swarmrt.dataset.generate)",
    }
    first = entries[names[0]]
    manifest["control_rate_hz"] = 1.0 / float(__import__("yaml").safe_load(first["config"])["nmpc"]["dt"])
    atomic_write_json(out / MANIFEST, manifest)
    return manifest
