"""``swarmrt`` command line. Each sub-command's module adds its own arguments; torch is never imported here.

swarmrt demo [--out DIR]                      fly the default 3-UAV triangle with link faults
swarmrt run CONFIG.yaml [--set k=v ...]       spawn sim + agents + supervisor as OS processes
swarmrt report RUN_DIR                        rebuild metrics.json and plots of a (partial) run folder
swarmrt replay RUN_DIR [--speed X] [--bus]    play run.mcap back into the live view or onto the bus
swarmrt sim --config CONFIG.yaml --standalone   the sim alone as MAVLink autopilots (vehicle.backend: mavlink)
swarmrt agent|sim|supervisor|router ...     one process role (field bring-up, systemd units; see --help)
swarmrt status|estop|mode ...                the operator's console: who is alive, E-stop, mode requests
swarmrt bench nmpc|bus|predict|residual|swarm|mavlink|live|regime [--json FILE]   benchmarks (print a table, write JSON)
swarmrt eval prediction|control|formation|noise|horizon|tsne|faults    the paper's tables and figures; the fault table
swarmrt train predictor|residual|refiner                        learned models (torch)
"""

from __future__ import annotations

import argparse
import importlib
import sys

from swarmrt import logs

BENCHES = {
    "nmpc": (
        "swarmrt.bench.nmpc",
        "closed-loop DNMPC solver benchmark (GN-RTI vs ipopt vs Opti) and --horizon-sweep",
    ),
    "bus": ("swarmrt.bench.bus", "one-way latency/throughput of the bus layer vs raw zenoh vs UDP"),
    "predict": ("swarmrt.bench.predict", "latency of one forward pass per predictor for 70 agents x 8 x 3"),
    "residual": ("swarmrt.bench.residual", "latency of one residual estimate (DDIM) for 1 and 70 agents"),
    "swarm": ("swarmrt.bench.swarm", "lockstep runs with 3/10/30 UAVs as real processes: tick cost, memory"),
    "mavlink": (
        "swarmrt.bench.mavlink",
        "setpoint/telemetry latency over MAVLink to the simulated autopilot; agent CPU per tick vs the bus",
    ),
    "live": ("swarmrt.bench.live", "deadline misses of realtime 3-UAV runs with and without the live view"),
    "regime": ("swarmrt.bench.regime", "magnitude of each second-round sim effect and what it does to hold"),
}


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks (commands, not tests): print a table and write JSON",
        description="Benchmarks print a table and, with --json, write machine-readable results.",
    )
    bsub = p.add_subparsers(dest="bench", required=True, metavar="{" + ",".join(BENCHES) + "}")
    for name, (mod, help_) in BENCHES.items():
        bp = bsub.add_parser(name, help=help_, description=help_)
        bp.set_defaults(_module=mod)
        try:
            importlib.import_module(mod).add_arguments(bp)
        except ModuleNotFoundError as exc:  # a benchmark whose module is not there yet
            bp.set_defaults(_missing=str(exc))


EVALS = {
    "control": "Table III: force-prediction and tracking error of DNMPC and GP/DNN/GPT/DM-NMPC",
    "formation": "Table IV: formation RMSE at d_ref in {1.2, 0.8} m x v in {8, 10} m/s",
    "noise": "Fig. 5: inter-UAV distance convergence under Gaussian and Cauchy disturbances",
    "horizon": "Fig. 6: hover tracking error and solve time against the NMPC horizon N",
    "tsne": "Fig. 7: t-SNE of true against estimated residuals",
    "faults": "field safety: every fault (kills, link sweeps, fuzz, outage, real drop) as a pass/fail table",
    "follow": "a formation following a leader on references built from its predicted key points",
    "residual": "offline force-forecast RMSE of every residual method on recorded flights (CSV control logs, ULog)",
}
TRAINERS = {
    "predictor": ("swarmrt.predictor.train", "train the trajectory predictor"),
    "residual": ("swarmrt.residual.train", "train a residual model: diffusion, gp, dnn or gpt"),
    "refiner": ("swarmrt.predictor.refine", "train the diffusion refinement of the predictor's forecast"),
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="swarmrt",
        description="Runtime for UAV swarms flying tight formations with distributed NMPC and learned dynamics.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="examples:\n"
        "  swarmrt demo                                        # 3 UAVs, 30 s, 10% loss, 50 ms delay\n"
        "  swarmrt run deploy/configs/faults-heavy.yaml        # 20% loss, 100 ms delay\n"
        "  swarmrt run deploy/configs/local_sim.yaml --set nmpc.solver=ipopt --set duration_s=10\n"
        "  swarmrt bench nmpc --json nmpc.json                 # solver benchmark\n"
        "  swarmrt report runs/<time>-<name>                   # rebuild metrics + plots of a killed run\n"
        "results go to runs/<time>-<name>/ (metrics.json, ticks.csv, plots, logs/)\n"
        "run/demo exit codes: 0 ok or degraded, 1 a process failed, 2 bad config, 3 safety_violation,\n"
        "  4 incomplete, 130 interrupted (see swarmrt run --help)",
    )
    logs.add_argument(parser)  # `swarmrt --log-level DEBUG bench ...`; run/demo take it after the command too
    sub = parser.add_subparsers(dest="command", required=True)
    _add_bench(sub)
    importlib.import_module("swarmrt.dataset.commands").add_parser(sub)
    ev = sub.add_parser("eval", help="evaluations that reproduce the paper's tables")
    esub = ev.add_subparsers(dest="eval", required=True)
    ep = esub.add_parser(
        "prediction", help="Table I: ADE/FDE of every predictor on our dataset and real data"
    )
    ep.set_defaults(_module="swarmrt.evaluation.prediction")
    importlib.import_module("swarmrt.evaluation.prediction").add_arguments(ep)
    for name, help_ in EVALS.items():
        e = esub.add_parser(
            name,
            help=help_,
            description=importlib.import_module(f"swarmrt.evaluation.{name}").__doc__,
            formatter_class=argparse.RawDescriptionHelpFormatter,
        )
        e.set_defaults(_module=f"swarmrt.evaluation.{name}")
        importlib.import_module(f"swarmrt.evaluation.{name}").add_arguments(e)
    tr = sub.add_parser("train", help="train learned models (torch)")
    tsub = tr.add_subparsers(dest="train", required=True)
    for name, (_, help_) in TRAINERS.items():
        tsub.add_parser(name, help=f"{help_} (see: swarmrt train {name} --help)")
    for name, mod in (
        ("run", "swarmrt.run.launch"),
        ("demo", "swarmrt.run.launch"),
        ("report", "swarmrt.run.rebuild"),
        ("replay", "swarmrt.run.replay"),
        ("pki", "swarmrt.security.commands"),
        ("deploy", "swarmrt.security.commands"),
        ("sim", "sim.mavlink.standalone"),
    ):
        try:
            m = importlib.import_module(mod)
        except ModuleNotFoundError:
            continue
        getattr(m, f"add_{name}_parser")(sub)
    importlib.import_module("swarmrt.run.console").add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    console = importlib.import_module("swarmrt.run.console")
    if console.is_role_command(argv):  # agent, sim, supervisor, router: the role's own argparse
        return console.run_role(argv)
    if argv[:1] == ["train"] and len(argv) > 1 and argv[1] in TRAINERS:  # each trainer has its own argparse
        return int(importlib.import_module(TRAINERS[argv[1]][0]).main(argv[2:]) or 0)
    args = build_parser().parse_args(argv)
    logs.setup(args.log_level, role="swarmrt")
    if getattr(args, "_missing", None):
        print(f"swarmrt: this command is not available: {args._missing}", file=sys.stderr)
        return 2
    if args.command in ("bench", "eval"):
        return int(importlib.import_module(args._module).run(args) or 0)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
