"""Process logging: one stderr handler whose lines carry wall time and sim time.

Every module logs through ``log = logging.getLogger(__name__)``, so the hierarchy follows the packages
(``swarmrt.run.launch``, ``sim.server``, ``agents.drone``). A process entry point calls :func:`setup` once,
with the ``--log-level`` of :func:`add_argument`; a line then reads::

    17:42:03.512 t=12.35 INFO  agents.drone uav0: mode fly -> hold (ModeRequest)

wall clock (local, ms), sim time of the last tick (``t=-`` before the first), level, logger, the process's
role (``sim``, ``supervisor``, ``uav0``, ...), message. The tick loops publish sim time with
:func:`set_sim_time` (one attribute assignment: cheap enough for the agent's tick); it is read only when a
record is emitted, and nothing is formatted for a record below the level.

Levels: ``setup(level)`` sets the project's packages (``swarmrt``, ``sim``, ``agents``, ``bus_schemas``) to
``level`` and the root logger, i.e. third-party libraries, to WARNING at the most verbose (a ``DEBUG`` run
does not drown in matplotlib's font search). The handler writes to whatever ``sys.stderr`` is at emit time
(so pytest's ``capsys`` sees it); calling :func:`setup` again replaces it, never adds a second one.
Under systemd stderr goes to the journal (``journalctl -u swarmrt-agent@0``); under ``swarmrt run`` each
child's stderr goes to ``RUN/logs/<name>.log``.
"""

from __future__ import annotations

import logging
import sys

LEVELS = ("DEBUG", "INFO", "WARNING", "ERROR")
PACKAGES = ("swarmrt", "sim", "agents", "bus_schemas")
DATEFMT = "%H:%M:%S"


class SimClock:
    """Process-wide sim time for log lines: ``t`` is the last tick's time in s, ``None`` before the first."""

    __slots__ = ("t",)

    def __init__(self) -> None:
        self.t: float | None = None


clock = SimClock()
_level = "INFO"


def set_sim_time(t: float | None) -> None:
    """Sim time (s) that the next log lines show; ``None`` shows ``t=-``. Call it once per tick."""
    clock.t = t


def current_level() -> str:
    """The level name of the last :func:`setup` (``INFO`` if none): what a launcher passes to its children."""
    return _level


class SimTimeFilter(logging.Filter):
    """Adds ``record.sim_t`` ("12.35" or "-") from :data:`clock`; runs only for records being emitted."""

    def filter(self, record: logging.LogRecord) -> bool:
        t = clock.t
        record.sim_t = "-" if t is None else f"{t:.2f}"
        return True


class StderrHandler(logging.StreamHandler):
    """A StreamHandler on the *current* ``sys.stderr`` (looked up at each emit, not at creation)."""

    def __init__(self, level: int = logging.NOTSET) -> None:
        logging.Handler.__init__(self, level)

    @property
    def stream(self):  # noqa: D102 (StreamHandler reads self.stream)
        return sys.stderr


def formatter(role: str = "") -> logging.Formatter:
    """The line format; ``role`` names the process (``uav0``); ``%`` in it is taken literally."""
    who = f" {role.replace('%', '%%')}" if role else ""
    return logging.Formatter(
        f"%(asctime)s.%(msecs)03d t=%(sim_t)s %(levelname)-5s %(name)s{who}: %(message)s", datefmt=DATEFMT
    )


def parse_level(level: str | int) -> int:
    """``"DEBUG"``/``"info"``/``logging.INFO`` -> the int level; ValueError naming the choices otherwise."""
    if isinstance(level, int):
        return level
    name = str(level).upper()
    if name not in LEVELS:
        raise ValueError(f"log level must be one of {', '.join(LEVELS)}, got {level!r}")
    return logging.getLevelName(name)


def setup(level: str | int = "INFO", role: str = "") -> logging.Handler:
    """Install the stderr handler on the root logger (replacing one a previous call installed) and set
    the levels (see the module docstring). Returns the handler."""
    global _level
    lvl = parse_level(level)
    _level = logging.getLevelName(lvl)
    root = logging.getLogger()
    for h in list(root.handlers):
        if getattr(h, "_swarmrt", False):
            root.removeHandler(h)
    handler = StderrHandler()
    handler._swarmrt = True  # type: ignore[attr-defined]
    handler.addFilter(SimTimeFilter())
    handler.setFormatter(formatter(role))
    root.addHandler(handler)
    root.setLevel(max(lvl, logging.WARNING))
    for pkg in PACKAGES:
        logging.getLogger(pkg).setLevel(lvl)
    return handler


def add_argument(parser, default: str = "INFO") -> None:
    """``--log-level {DEBUG,INFO,WARNING,ERROR}`` on an argparse parser. A sub-command's parser passes
    ``default=argparse.SUPPRESS`` so that it does not overwrite the value given before the sub-command."""
    parser.add_argument(
        "--log-level",
        default=default,
        type=str.upper,
        choices=LEVELS,
        help="diagnostics on stderr at this level and above (default INFO)",
    )
