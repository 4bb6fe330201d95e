"""Console commands a field team uses: one per process role, and the operator's status / e-stop / mode.

=================================================  =====================================================
``swarmrt agent --id N --config F [--drone-file D]``  one UAV's agent (``python -m agents``), on its drone
``swarmrt sim --config F``                          the simulator process (``python -m sim``); with
                                                    ``--standalone``: the MAVLink autopilots alone
``swarmrt supervisor --config F --out DIR``         the recorder and judge (``python -m swarmrt.run.supervisor``)
``swarmrt router --zenoh-config F``                 the ground-station zenoh router (``swarmrt.run.router``)
``swarmrt status``                                  who is alive, modes, link quality, config fingerprints
``swarmrt estop`` / ``swarmrt mode hold --uav 1``   E-stop every agent / ask for a mode
=================================================  =====================================================

The role commands are the entry points themselves: the same arguments, the same exit codes (an agent or a
sim refused for a config that differs from the supervisor's exits 5), the same log lines (wall time, sim
time, role) on stderr, i.e. the journal under systemd (``deploy/systemd/``). ``swarmrt X --help`` explains
each. Unlike a child of ``swarmrt run`` they do not die with their parent shell.
"""

from __future__ import annotations

import argparse
import importlib

from swarmrt.run import doctor, ops

ROLES = {
    "agent": ("agents.__main__", "one UAV's agent process (on its drone): swarmrt agent --id N --config F"),
    "sim": ("sim.__main__", "the simulator process; --standalone: the MAVLink autopilots alone"),
    "supervisor": ("swarmrt.run.supervisor", "the supervisor: records and judges the run, config reference"),
    "router": ("swarmrt.run.router", "the ground-station zenoh router"),
}


def is_role_command(argv: list[str]) -> bool:
    """Whether ``argv`` is a role command run by its own entry point (``sim --standalone`` is not)."""
    return bool(argv) and argv[0] in ROLES and not (argv[0] == "sim" and "--standalone" in argv)


def run_role(argv: list[str]) -> int:
    """``swarmrt <role> ARGS``: the role's entry point with ``ARGS`` (its own argparse and ``--help``)."""
    name, rest = argv[0], argv[1:]
    mod = importlib.import_module(ROLES[name][0])
    return int(mod.cli(rest, prog=f"swarmrt {name}") or 0)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """The commands in ``swarmrt --help`` (the role commands are dispatched before parsing, see
    :func:`is_role_command`; ``sim`` is registered by ``sim.mavlink.standalone``)."""
    for name, (_, help_) in ROLES.items():
        if name != "sim":
            sub.add_parser(name, help=help_, add_help=False)
    p = sub.add_parser("status", help="who is alive, modes, link quality, config fingerprints",
                       description=ops.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ops.add_bus_args(p)
    p.add_argument("--wait", type=float, default=1.5, help="listen this long [s] (default 1.5)")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.set_defaults(func=ops.cmd_status)
    p = sub.add_parser("estop", help="E-stop every agent (latched; an NMPC hover, not a motor cut)",
                       description=ops.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    ops.add_bus_args(p)
    p.add_argument("--reason", default="operator", help="free text for the agents' logs")
    _sender_args(p)
    p.set_defaults(func=ops.cmd_estop)
    p = sub.add_parser("mode", help="ask every agent (or --uav N) for a mode: hold, land, fly, idle",
                       description=ops.__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)  # fmt: skip
    p.add_argument("mode_name", choices=("hold", "land", "fly", "idle"), metavar="MODE",
                   help="hold, land, fly or idle")  # fmt: skip
    p.add_argument("--uav", type=int, default=None, help="only this UAV (default: every UAV)")
    ops.add_bus_args(p)
    _sender_args(p)
    p.set_defaults(func=ops.cmd_mode)
    doctor.add_doctor_parser(sub)


def _sender_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--src", default="operator", help="header.src of the message (the operator's identity)")
    p.add_argument("--wait", type=float, default=2.0, help="wait this long [s] for a subscriber")
