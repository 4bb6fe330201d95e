"""``python -m sim --config RUN.yaml --listen tcp/127.0.0.1:PORT [--connect ...]``: the simulator process."""

from __future__ import annotations

import argparse
import logging
import sys

from sim.server import SimServer
from swarmrt.bus import Bus
from swarmrt.procargs import ProcessArgs, Stop, add_common, die_with_parent, resolve

log = logging.getLogger("sim")  # not __name__: run as __main__


def main(pa: ProcessArgs) -> int:
    stop = Stop()
    with Bus(pa.bus) as bus:
        try:
            if pa.cfg.vehicle.backend == "mavlink":  # the UAVs are MAVLink autopilots (sim.mavlink)
                from sim.mavlink.server import MavlinkSimServer

                return MavlinkSimServer(pa.cfg, bus).run(stop)
            return SimServer(pa.cfg, bus).run(stop)
        except TimeoutError as exc:
            log.error("giving up at start-up: %s", exc)
            return 3


if __name__ == "__main__":
    die_with_parent()
    parser = argparse.ArgumentParser(prog="python -m sim", description="swarmrt simulator process")
    add_common(parser)
    sys.exit(main(resolve(parser.parse_args(), role="sim")))
