"""``python -m sim --config RUN.yaml --listen tcp/127.0.0.1:PORT [--connect ...]``: the simulator process."""

from __future__ import annotations

import argparse
import logging
import sys

from sim.server import SimServer
from swarmrt.bus import Bus
from swarmrt.configgate import EXIT_REFUSED, ConfigRefused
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
        except ConfigRefused as exc:
            log.error("refused to start the run: %s", exc)
            return EXIT_REFUSED


def cli(argv: list[str] | None = None, prog: str = "python -m sim") -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description="The simulator process (ground station): owns time and every UAV's true dynamics, "
        "publishes states, applies the agents' commands. It starts the run (tick 0) once the supervisor and "
        "every agent are ready and share the supervisor's config fingerprint; it exits 5 (refused) if one "
        "differs, naming the keys, and 3 if they are not ready within sim.startup_timeout_s. "
        "(`swarmrt sim --standalone` is the MAVLink autopilots alone, without the bus.)",
    )
    add_common(parser)
    return main(resolve(parser.parse_args(argv), role="sim"))


if __name__ == "__main__":
    die_with_parent()
    sys.exit(cli())
