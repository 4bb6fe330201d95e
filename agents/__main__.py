"""``python -m agents --id 3 --config RUN.yaml --listen ... --connect ...``: one UAV's agent process."""

from __future__ import annotations

import argparse
import sys

from agents.process import AgentProcess
from swarmrt.bus import Bus
from swarmrt.procargs import ProcessArgs, Stop, add_common, die_with_parent, resolve


def main(pa: ProcessArgs, uav: int) -> int:
    stop = Stop()
    with Bus(pa.bus) as bus:
        return AgentProcess(uav, pa.cfg, bus).run(stop)


if __name__ == "__main__":
    die_with_parent()
    parser = argparse.ArgumentParser(prog="python -m agents", description="swarmrt per-UAV agent process")
    parser.add_argument("--id", type=int, required=True, help="UAV index in the scenario (0-based)")
    add_common(parser)
    ns = parser.parse_args()
    sys.exit(main(resolve(ns, role=f"uav{ns.id}"), ns.id))
