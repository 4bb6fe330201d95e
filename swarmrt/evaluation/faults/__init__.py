"""``swarmrt eval faults [--quick] [--only NAME ...] --json F``: the field-safety fault table.

Runs every fault of the field-safety issue and prints one row per fault: what was done, the command that
redoes it, the criterion, the measured numbers and pass/fail. The JSON holds ``rows`` (each with ``fault``,
``command``, ``criterion``, ``measured``, ``pass``, ``skipped``, ``note``), ``all_pass`` (every row that ran
passed and none was skipped), ``skipped`` (rows that could not run here, with why) and the protocol of each
group (the docstrings of :mod:`.grid`, :mod:`.kills`, :mod:`.fuzz`, :mod:`.netdrop`, :mod:`.outage`).
Groups (``--only``): circle, swap, bursts (in-process sweeps); agent-killed-{realtime,lockstep}[-restart],
sim-killed, supervisor-killed, launcher-killed (real processes); fuzz, absurd-command; router-outage;
netdrop-40 (network namespaces: needs root and nftables, skipped otherwise); mavlink, mavlink-links, mavlink-net,
mavlink-bus (over simulated PX4 / ArduPilot autopilots). ``--quick`` shortens the runs
and fuzzes 10,000 payloads instead of 100,000 (it fits in CI); the full table takes ~15 min on 2 cores.
Exit code 0 when ``all_pass``, 1 otherwise.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from swarmrt.evaluation.faults.rows import FaultRow, skipped_row
from swarmrt.fileio import atomic_write_json

log = logging.getLogger(__name__)
Group = Callable[[bool, Path], list[FaultRow]]


def _one(module: str, fn: str, *args) -> Group:
    def run(quick: bool, work: Path) -> list[FaultRow]:
        got = getattr(importlib.import_module(f"swarmrt.evaluation.faults.{module}"), fn)(*args, quick, work)
        return got if isinstance(got, list) else [got]

    return run


def _grid(fn: str) -> Group:
    def run(quick: bool, work: Path) -> list[FaultRow]:  # noqa: ARG001
        return getattr(importlib.import_module("swarmrt.evaluation.faults.grid"), fn)(quick)

    return run


GROUPS: dict[str, Group] = {
    "circle": _grid("circle_rows"),
    "bursts": _grid("bursts_row"),
    "swap": _grid("swap_rows"),
    "agent-killed-realtime": _one("kills", "agent_killed_row", "realtime", False),
    "agent-killed-realtime-restart": _one("kills", "agent_killed_row", "realtime", True),
    "agent-killed-lockstep": _one("kills", "agent_killed_row", "lockstep", False),
    "agent-killed-lockstep-restart": _one("kills", "agent_killed_row", "lockstep", True),
    "sim-killed": _one("kills", "sim_killed_row"),
    "supervisor-killed": _one("kills", "supervisor_killed_row"),
    "launcher-killed": _one("kills", "launcher_killed_rows"),
    "fuzz": _one("fuzz", "fuzz_row"),
    "absurd-command": _one("fuzz", "absurd_row"),
    "router-outage": _one("outage", "router_outage_row"),
    "netdrop-40": _one("netdrop", "netdrop_row"),
    "mavlink": _one("mavlink", "mavlink_rows"),  # agents killed / restarted, sim killed / frozen over MAVLink
    "mavlink-links": _one("mavlink_links", "mavlink_links_rows"),  # supervisor killed, 40 % plan loss
    "mavlink-net": _one("mavlink_net", "mavlink_net_rows"),  # launcher killed, router outage, nftables drop
    "mavlink-bus": _one("mavlink_bus", "mavlink_bus_rows"),  # fuzz, absurd setpoints
}


def table(rows: list[FaultRow]) -> str:
    """The rows as a fixed-width text table (measured numbers in compact form)."""
    lines = [f"{'result':<7} {'fault':<58} measured"]
    for r in rows:
        res = "SKIP" if r.skipped else "pass" if r.passed else "FAIL"
        nums = ", ".join(f"{k}={_fmt(v)}" for k, v in r.measured.items()) or r.note
        lines.append(f"{res:<7} {r.fault[:58]:<58} {nums}")
    return "\n".join(lines)


def _fmt(v) -> str:
    if v is None:
        return "n/a"
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def evaluate(names: list[str], quick: bool, work: Path) -> dict:
    """Run the groups ``names``; returns the JSON document (rows, all_pass, skipped, wall times)."""
    from tqdm import tqdm

    rows: list[FaultRow] = []
    walls: dict[str, float] = {}
    bar = tqdm(total=len(names), desc="eval faults", unit="group", file=sys.stderr, disable=None)
    for i, name in enumerate(names, 1):
        bar.set_postfix_str(name)
        print(f"[{i}/{len(names)}] {name} ...", flush=True)
        t0 = time.monotonic()
        try:
            got = GROUPS[name](quick, work)
        except Exception as exc:  # a harness failure is a failed row, never a silent gap
            log.exception("fault group %s failed to run", name)
            got = [FaultRow(fault=name, command=f"swarmrt eval faults --only {name}", criterion="runs",
                            measured={}, passed=False, note=f"{type(exc).__name__}: {exc}")]  # fmt: skip
        walls[name] = round(time.monotonic() - t0, 1)
        rows += got
        for r in got:
            print(f"    {'SKIP' if r.skipped else 'pass' if r.passed else 'FAIL'}: {r.fault}", flush=True)
        bar.update(1)
    bar.close()
    ran = [r for r in rows if not r.skipped]
    return {
        "rows": [r.to_json() for r in rows],
        "all_pass": bool(ran) and all(r.passed for r in ran) and len(ran) == len(rows),
        "skipped": [{"fault": r.fault, "why": r.note} for r in rows if r.skipped],
        "quick": quick,
        "wall_s": walls,
        "protocol": {
            m: importlib.import_module(f"swarmrt.evaluation.faults.{m}").__doc__.strip()
            for m in (
                "grid",
                "kills",
                "fuzz",
                "outage",
                "netdrop",
                "mavlink",
                "mavlink_links",
                "mavlink_net",
                "mavlink_bus",
            )
        },  # fmt: skip
    }


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--quick", action="store_true", help="short runs and 10,000 fuzz payloads (fits in CI)")
    p.add_argument("--only", nargs="+", choices=sorted(GROUPS), default=None, metavar="NAME",
                   help=f"run only these groups ({', '.join(GROUPS)})")  # fmt: skip
    p.add_argument("--json", type=Path, default=None, help="write the table as JSON here")
    p.add_argument("--html", type=Path, default=None, metavar="F",
                   help="write the table as one self-contained HTML page here (coloured pass/fail rows)")  # fmt: skip
    p.add_argument("--work", type=Path, default=None, help="keep the run folders here (default: a temp dir)")


def run(args: argparse.Namespace) -> int:
    names = args.only or list(GROUPS)
    with tempfile.TemporaryDirectory(prefix="swarmrt-faults-") as tmp:
        work = args.work or Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        doc = evaluate(names, args.quick, work)
    print()
    print(table([FaultRow.model_validate(r) for r in doc["rows"]]))
    print(f"\nall_pass: {doc['all_pass']}" + (f" ({len(doc['skipped'])} skipped)" if doc["skipped"] else ""))
    if args.json is not None:
        atomic_write_json(args.json, doc)
        print(f"wrote {args.json}")
    if getattr(args, "html", None) is not None:
        from swarmrt.run.html_eval import write_faults_html

        print(f"wrote {write_faults_html(args.html, doc)}")
    return 0 if doc["all_pass"] else 1


__all__ = ["GROUPS", "FaultRow", "add_arguments", "evaluate", "run", "skipped_row", "table"]
