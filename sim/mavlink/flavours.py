"""The flavours by name: ``flavour("px4")``, ``flavour("ardupilot")``."""

from __future__ import annotations

from sim.mavlink.ardupilot import ArduPilot
from sim.mavlink.flavour import Flavour
from sim.mavlink.px4 import PX4

FLAVOURS = {"px4": PX4, "ardupilot": ArduPilot}


def flavour(name: str) -> Flavour:
    """A new flavour object called ``name`` (``px4`` or ``ardupilot``)."""
    if name not in FLAVOURS:
        raise ValueError(f"unknown MAVLink flavour {name!r}: px4 or ardupilot")
    return FLAVOURS[name]()
