"""``swarmrt eval horizon``: hover tracking error and solve time against the NMPC horizon N, with the residual
model in the loop (paper Fig. 6).

Protocol. 3-UAV triangle (d_ref 1.2 m) hovering at 2 m (``triangle-hover``) for ``--duration`` (default 60) s in
the Urban environment's disturbances, lockstep; for every N in ``--horizons`` and method (default ``dnmpc`` and
``dm``), trials with seeds 1000 + s. Per trial: tracking RMSE after 2 s, and the median and p90 of the NMPC
solve time (the solver call alone, all agents' ticks pooled) and of the residual model's call. The residual
model's own horizon T is fixed by its checkpoint; the NMPC holds its last value beyond T (and uses the
first N rows when N < T). The figure marks the paper's 50 ms real-time line.
"""

from __future__ import annotations

import argparse

import numpy as np

from swarmrt.evaluation.common import (
    EVAL_SEED0,
    Case,
    add_common_arguments,
    case_tree,
    check_methods,
    fmt,
    group,
    parse_methods,
    run_cases,
    save_outputs,
)

HORIZONS = (4, 8, 12, 16, 24, 32, 48)


def tree(n: int, seed: int, duration: float, method: str, ckpt_dir) -> dict:
    from swarmrt.dataset.paper import ENVIRONMENTS

    base = {
        "swarm": "horizon",
        "duration_s": duration,
        "seed": seed,
        "scenario": {
            "name": "triangle-hover",
            "params": {"d_ref": 1.2, "altitude": 2.0, "duration": duration},
        },
        "nmpc": {"horizon": n},
        "sim": {"disturbances": ENVIRONMENTS["urban"]},
    }
    return case_tree(base, method, ckpt_dir)


def plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmrt.plots import save_figure

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    for m in dict.fromkeys(r["method"] for r in rows):
        sel = sorted((r for r in rows if r["method"] == m), key=lambda r: r["horizon"])
        n = [r["horizon"] for r in sel]
        a1.errorbar(n, [r["tracking_err_m"]["mean"] for r in sel], [r["tracking_err_m"]["std"] for r in sel],
                    marker="o", capsize=2, label=m)  # fmt: skip
        a2.plot(n, [r["solve_ms_median"]["mean"] for r in sel], marker="o", label=f"{m}: NMPC solve")
        a2.plot(
            n, [r["tick_model_ms"]["mean"] for r in sel], marker="s", ls="--", label=f"{m}: solve + residual"
        )
    a2.axhline(50.0, color="r", lw=1, label="50 ms (paper's real-time line)")
    a1.set(xlabel="NMPC horizon N", ylabel="hover tracking RMSE [m]")
    a2.set(xlabel="NMPC horizon N", ylabel="median time per tick [ms]", yscale="log")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("swarmrt eval horizon (Fig. 6)")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 1.5 h on the 2-core machine with the defaults (7 horizons x dnmpc, dm x 10 seeds x "
        "60 s, --jobs 2; dm at N >= 24 dominates; extrapolated from one 3 s trial per method with this "
        "module's own cases, measured 2026-12-15 on the 2-core machine under load, so rather an upper bound)."
        " Progress bar with ETA on stderr when it is a terminal."
    )
    add_common_arguments(p, duration=60.0, methods=("dnmpc", "dm"))
    p.add_argument(
        "--horizons", default=",".join(map(str, HORIZONS)), help="comma list of N (default %(default)s)"
    )


def run(args: argparse.Namespace) -> int:
    methods = parse_methods(args.methods)
    check_methods(methods, args.ckpt_dir)
    try:
        ns = [int(x) for x in args.horizons.split(",") if x.strip()]
    except ValueError:
        raise SystemExit(f"--horizons: expected a comma list of integers, got {args.horizons!r}") from None
    cases = [
        Case({"method": m, "horizon": n, "seed": s}, tree(n, EVAL_SEED0 + s, args.duration, m, args.ckpt_dir))
        for n in ns
        for m in methods
        for s in range(args.seeds)
    ]
    results = run_cases(cases, args.jobs, "eval horizon")
    for r in results:
        r["tick_model_ms"] = r["solve_ms_median"] + r["residual_ms_median"]
    rows = group(results, ("method", "horizon"), ("tracking_err_m", "solve_ms_median", "solve_ms_p90",
                                                  "residual_ms_median", "tick_model_ms"))  # fmt: skip
    print(f"\nFig. 6 ({args.seeds} trials x {args.duration:g} s hover each; mean ± std over trials)")
    print(f"  {'method':<7} {'N':>3} {'tracking [m]':>16} {'solve median [ms]':>18} {'residual [ms]':>14}")
    for r in rows:
        print(f"  {r['method']:<7} {r['horizon']:>3} {fmt(r['tracking_err_m'], 4):>16} "
              f"{r['solve_ms_median']['mean']:>18.3f} {r['residual_ms_median']['mean']:>14.3f}")  # fmt: skip
    save_outputs(args, "horizon", plot, rows, {"rows": rows, "trials": results, "protocol": __doc__.strip()})
    return int(not np.isfinite([r["tracking_err_m"]["mean"] for r in rows]).all())
