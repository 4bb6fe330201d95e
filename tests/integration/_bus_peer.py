"""Second process for tests/integration/test_bus_loopback.py (run by path with ``sys.executable``).

Echo peer for one UAV: for every valid Command on ``cmd(swarm, uav)`` it publishes one garbage payload and
then a DroneState with the same ``k`` on ``state(swarm, uav)``. It holds a liveliness token
``alive(swarm, "agent", uav)``. Prints ``READY`` once its publisher matches, and on ``quit`` (stdin) or
stdin EOF prints one JSON line of counters and exits 0.
"""

from __future__ import annotations

import argparse
import json
import select
import sys
import time

from bus_schemas import Command, DroneState, Sequencer, keys
from swarmrt.bus import Bus, loopback_config

GARBAGE = b"\xc1 not msgpack \xff"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--connect", type=int, required=True)
    ap.add_argument("--swarm", default="test")
    ap.add_argument("--uav", type=int, default=1)
    args = ap.parse_args(argv)

    with Bus(loopback_config(args.port, [args.connect], lease_ms=1000)) as bus:
        cmds = bus.subscribe(keys.cmd(args.swarm, args.uav), Command)
        state_key = keys.state(args.swarm, args.uav)
        pub = bus.publisher(state_key)
        token = bus.declare_token(keys.alive(args.swarm, "agent", args.uav))
        if not pub.wait_matching(20.0):
            print("NO-MATCH", flush=True)
            return 2
        print("READY", flush=True)
        seq = Sequencer(f"uav{args.uav}")
        echoed: list[int] = []
        while True:
            for _, cmd, _ in cmds.drain():
                bus.put_raw(state_key, GARBAGE)
                pub.put(
                    DroneState(
                        header=seq.next(time.monotonic()),
                        uav=args.uav,
                        k=cmd.k,
                        t=cmd.t,
                        pos=cmd.force,
                        vel=(0.0, 0.0, 0.0),
                        acc=(0.0, 0.0, 0.0),
                    )
                )
                echoed.append(cmd.k)
            ready, _, _ = select.select([sys.stdin], [], [], 0.001)
            if ready:
                line = sys.stdin.readline()
                if not line or line.strip() == "quit":
                    break
        token.undeclare()
        print(
            json.dumps(
                {
                    "received": cmds.received,
                    "decode_errors": cmds.decode_errors,
                    "last_error": cmds.last_error.reason if cmds.last_error else None,
                    "echoed": echoed,
                }
            ),
            flush=True,
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
