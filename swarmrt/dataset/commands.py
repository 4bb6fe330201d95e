"""``swarmrt dataset generate | stats | plot`` (argument parsing and printing only)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _generate(args: argparse.Namespace) -> int:
    from swarmrt.dataset.generate import generate

    try:
        man = generate(args.out, args.seed, args.scenarios, args.jobs)
    except ValueError as exc:
        print(f"swarmrt dataset generate: {exc}", file=sys.stderr)
        return 2
    total = sum(s["frames"] for s in man["scenarios"].values())
    print(
        f"wrote {args.out}/: {len(man['scenarios'])} scenarios, {total} frames at {man['frame_rate_hz']:g} Hz, "
        f"content sha256 {man['content_sha256'][:16]}..."
    )
    for name, s in man["scenarios"].items():
        print(
            f"  {name:<11} {s['frames']:>5} frames  {s['control_ticks']:>5} control ticks  {s['wall_s']:6.1f} s"
        )
    return 0


def _stats(args: argparse.Namespace) -> int:
    from swarmrt.dataformat import Dataset, DatasetError
    from swarmrt.dataset.stats import format_table, scenario_stats
    from swarmrt.fileio import atomic_write_json

    try:
        ds = Dataset(args.dir)
    except DatasetError as exc:
        print(f"swarmrt dataset stats: {exc}", file=sys.stderr)
        return 2
    rate = float(ds.manifest["frame_rate_hz"])
    all_stats = {}
    for name in ds.scenarios:
        f = ds.frames(name)
        all_stats[name] = scenario_stats(f.pos, f.vel, f.acc, rate, f.intention, f.sector)
    print(format_table(all_stats))
    if args.json:
        atomic_write_json(
            args.json,
            {
                "dataset": str(args.dir),
                "content_sha256": ds.manifest["content_sha256"],
                "scenarios": all_stats,
            },
        )
        print(f"wrote {args.json}")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from swarmrt.dataformat import Dataset, DatasetError
    from swarmrt.dataset.plot import plot_scenario

    try:
        ds = Dataset(args.dir)
        f = ds.frames(args.scenario)
    except DatasetError as exc:
        print(f"swarmrt dataset plot: {exc}", file=sys.stderr)
        return 2
    png = args.out or Path(args.dir) / f"{args.scenario}.png"
    plot_scenario(f, png)
    print(f"wrote {png}")
    return 0


def add_parser(sub) -> None:
    p = sub.add_parser(
        "dataset",
        help="generate, summarise and plot the six-scenario 4D swarm dataset",
        description="The paper's six scenarios (Table II) flown in closed loop by our simulator.",
    )
    dsub = p.add_subparsers(dest="dataset_cmd", required=True)
    g = dsub.add_parser(
        "generate",
        help="fly every scenario and write CSV + manifest (progress bar)",
        description="Fly the six scenarios in closed loop and write the dataset (CSV + manifest). Duration: about "
        "1.5 min on the 2-core machine (91 s with --jobs 2, docs/BENCHMARKS.md). Progress bar on stderr.",
    )
    g.add_argument("--out", type=Path, required=True, help="dataset folder")
    g.add_argument("--seed", type=int, default=0, help="seed of paths, disturbances and links (default 0)")
    g.add_argument(
        "--scenarios", nargs="+", default=None, metavar="NAME", help="subset, e.g. U1-Dense L1-Indoor"
    )
    g.add_argument("--jobs", type=int, default=2, help="scenarios flown in parallel processes (default 2)")
    g.set_defaults(func=_generate)
    s = dsub.add_parser("stats", help="print Table II: our statistics beside the paper's")
    s.add_argument("dir", type=Path, help="dataset folder")
    s.add_argument("--json", type=Path, default=None, help="write the statistics as JSON")
    s.set_defaults(func=_stats)
    q = dsub.add_parser("plot", help="Fig. 4 for one scenario: 3-D view plus front, top and side projections")
    q.add_argument("dir", type=Path, help="dataset folder")
    q.add_argument("--scenario", required=True, help="e.g. U1-Dense")
    q.add_argument("--out", type=Path, default=None, help="PNG path (default DIR/<scenario>.png)")
    q.set_defaults(func=_plot)
