"""Export a swarmrt dataset's control logs as control-log CSV files (:mod:`swarmrt.dataset.controllog`).

``python -m swarmrt.dataset.controllog_export --data DS --out DIR [--split test] [--scenarios A B]`` writes
``DIR/<scenario>.controllog.csv``: the dataset's rows (only those of ``split``'s time block when given) with
ids ``uav0..``, the simulator's true residual as dx..dz and the nominal mass ``nmpc.mass`` as the mass column.
Floats are written with ``repr``, so reading a file back gives the dataset's float64 values bit for bit and the
same residual windows (``tests/unit/test_residual_controllog.py``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from swarmrt.dataformat import ControlLog, Dataset
from swarmrt.dataset.controllog import SUFFIX, controllog_text
from swarmrt.fileio import atomic_write_text
from swarmrt.residual.data import tick_splits

FIELDS = ("t", "k", "uav", "omega", "u", "delta")


def export_dataset(
    root: str | Path, out: str | Path, split: str | None = None, scenarios: list[str] | None = None
) -> list[Path]:
    """Write the control-log CSV of each scenario of dataset ``root`` into ``out``; returns the files."""
    import yaml

    ds = Dataset(root)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for s in scenarios or ds.scenarios:
        log = ds.control(s)
        if split is not None:
            fr = ds.frames(s)
            keep = tick_splits(log.t, fr.t, fr.split) == split
            log = ControlLog(s, *(getattr(log, f)[keep] for f in FIELDS))
        mass = float(yaml.safe_load(ds.manifest["scenarios"][s]["config"])["nmpc"]["mass"])
        path = out / f"{s}{SUFFIX}"
        atomic_write_text(path, controllog_text(log, mass=mass))
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m swarmrt.dataset.controllog_export", description=__doc__)
    p.add_argument("--data", required=True, type=Path, help="swarmrt dataset folder")
    p.add_argument("--out", required=True, type=Path, help="folder for the .controllog.csv files")
    p.add_argument("--split", choices=("train", "val", "test"), help="only this split's time block")
    p.add_argument("--scenarios", nargs="+", help="scenarios to export (default: all)")
    args = p.parse_args(argv)
    for f in export_dataset(args.data, args.out, args.split, args.scenarios):
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
