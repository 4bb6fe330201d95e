"""``swarmrt eval formation``: formation-constraint RMSE of nominal DNMPC and GP/DNN/GPT/DM-NMPC at
d_ref in {1.2, 0.8} m x v in {8, 10} m/s (paper Table IV), with the observer baselines hold, dob and l1 (and,
by name, the variants of :data:`swarmrt.evaluation.common.METHODS`).

Protocol. 3-UAV equilateral triangle with side d_ref on ``triangle-circle`` (radius 20 m, 2 m altitude) at
speed v, in the Urban environment's disturbances (:data:`swarmrt.dataset.paper.ENVIRONMENTS`: mass error, drag,
gusty wind, force noise, downwash), d_min 0.5 m, ``--duration`` simulated seconds in lockstep; trial s uses
seed 1000 + s. Metric: RMS of ``C_ij = ||p_i - p_j|| - d_ref`` over the three pairs after 2 s (paper eq. 1);
mean ± std over the trials. Each row also has ``paired_vs`` on ``formation_rmse_m`` (and ``paired_vs_by_metric``
on tracking and separation violations; :mod:`swarmrt.evaluation.paired`) and ``training_seed``. Note the dataset's flights are slower (its speeds are Table II's, 1-5 m/s), so
8-10 m/s asks the learned models to extrapolate.
"""

from __future__ import annotations

import argparse

from swarmrt.evaluation.common import (
    EVAL_SEED0,
    Case,
    add_common_arguments,
    add_row_fields,
    case_tree,
    check_methods,
    fmt,
    group,
    grouped_bars,
    parse_methods,
    run_cases,
    save_outputs,
)
from swarmrt.evaluation.control import DEFAULT_METHODS

D_REFS = (1.2, 0.8)
SPEEDS = (8.0, 10.0)


def tree(d_ref: float, speed: float, seed: int, duration: float, method: str, ckpt_dir) -> dict:
    from swarmrt.dataset.paper import ENVIRONMENTS

    base = {
        "swarm": "formation",
        "duration_s": duration,
        "seed": seed,
        "scenario": {
            "name": "triangle-circle",
            "params": {"d_ref": d_ref, "speed": speed, "radius": 20.0, "altitude": 2.0, "duration": duration},
        },
        "nmpc": {"d_min": 0.5},
        "sim": {"disturbances": ENVIRONMENTS["urban"]},
    }
    return case_tree(base, method, ckpt_dir)


def plot(rows: list[dict], path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from swarmrt.plots import save_figure

    fig, ax = plt.subplots(figsize=(8, 4))
    grouped_bars(
        ax,
        rows,
        lambda r: (r["d_ref_m"], r["v_mps"]),
        "formation_rmse_m",
        lambda g: f"d={g[0]:g} m\nv={g[1]:g} m/s",
    )
    ax.set_ylabel("formation RMSE [m]")
    ax.legend()
    ax.set_title("swarmrt eval formation (Table IV): mean ± std over trials")
    fig.tight_layout()
    save_figure(fig, path)
    plt.close(fig)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.epilog = (
        "Duration: about 1 h on the 2-core machine with the defaults (4 settings x 6 methods x 10 seeds x 20 "
        "s, --jobs 2; gpt and dm dominate; extrapolated from one 3 s trial per method with this module's own "
        "cases, measured 2026-12-15 on the 2-core machine under load, so rather an upper bound). Progress bar"
        " with ETA on stderr when it is a terminal."
    )
    add_common_arguments(p, duration=20.0, methods=DEFAULT_METHODS)


def run(args: argparse.Namespace) -> int:
    methods = parse_methods(args.methods)
    check_methods(methods, args.ckpt_dir)
    cases = [
        Case(
            {"method": m, "d_ref_m": d, "v_mps": v, "seed": s},
            tree(d, v, EVAL_SEED0 + s, args.duration, m, args.ckpt_dir),
        )
        for d in D_REFS
        for v in SPEEDS
        for m in methods
        for s in range(args.seeds)
    ]
    results = run_cases(cases, args.jobs, "eval formation")
    rows = group(results, ("method", "d_ref_m", "v_mps"),
                 ("formation_rmse_m", "tracking_err_m", "min_separation_m", "separation_violations"))  # fmt: skip
    add_row_fields(rows, results, ("d_ref_m", "v_mps"),
                   ("formation_rmse_m", "tracking_err_m", "separation_violations"), args.ckpt_dir)  # fmt: skip
    print(f"\nTable IV ({args.seeds} trials x {args.duration:g} s each; formation RMSE [m], mean ± std)")
    print(f"  {'method':<8} {'d_ref':>6} {'v':>5} {'formation RMSE':>18} {'min sep [m]':>12}")
    for r in rows:
        print(f"  {r['method']:<8} {r['d_ref_m']:>6.1f} {r['v_mps']:>5.0f} {fmt(r['formation_rmse_m'], 4):>18} "
              f"{r['min_separation_m']['mean']:>12.3f}")  # fmt: skip
    save_outputs(
        args, "formation", plot, rows, {"rows": rows, "trials": results, "protocol": __doc__.strip()}
    )
    return 0
