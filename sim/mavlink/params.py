"""The simulated autopilot's parameter table (:class:`ParamStore`), with the flavour's integer encoding
(bytewise for PX4, C-cast for ArduPilot: :mod:`swarmrt.mavlink_codec`). Names at most 16 characters, the
order fixed, so ``param_index`` is stable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarmrt.mavlink_codec import REAL32, decode, encode

__all__ = ["REAL32", "Param", "ParamStore", "decode", "encode"]


@dataclass
class Param:
    """One parameter: ``name`` (<= 16 chars), ``ptype`` (``MAV_PARAM_TYPE``), ``value``, ``lo``/``hi`` bounds."""

    name: str
    ptype: int
    value: float | int
    lo: float = -math.inf
    hi: float = math.inf


class ParamStore:
    """An ordered parameter table with the flavour's integer encoding (``bytewise``: PX4; else C-cast)."""

    def __init__(self, params: list[Param], bytewise: bool) -> None:
        for p in params:
            if len(p.name) > 16:
                raise ValueError(f"parameter name {p.name!r} is longer than 16 characters")
        self._list = list(params)
        self._by_name = {p.name: p for p in self._list}
        self.bytewise = bytewise

    def __len__(self) -> int:
        return len(self._list)

    def __getitem__(self, name: str) -> float | int:
        return self._by_name[name].value

    def names(self) -> list[str]:
        return [p.name for p in self._list]

    def lookup(self, name: str | None, index: int) -> tuple[int, Param] | None:
        """The parameter named ``name`` (when ``index`` is -1) or at ``index``, with its index; None if none."""
        if index >= 0:
            return (index, self._list[index]) if index < len(self._list) else None
        p = self._by_name.get(name or "")
        return None if p is None else (self._list.index(p), p)

    def wire(self, p: Param) -> float:
        return encode(p.value, p.ptype, self.bytewise)

    def set(self, name: str, wire: float, ptype: int) -> tuple[int, Param]:
        """Apply a ``PARAM_SET`` (the wire value of declared type ``ptype``); returns (index, param).

        Raises KeyError for an unknown name, ValueError for a type other than the parameter's or a value
        outside its bounds (the table is unchanged then).
        """
        found = self.lookup(name, -1)
        if found is None:
            raise KeyError(name)
        i, p = found
        if ptype != p.ptype:
            raise ValueError(f"{name} is of type {p.ptype}, PARAM_SET said {ptype}")
        v = decode(wire, ptype, self.bytewise)
        if not p.lo <= v <= p.hi:
            raise ValueError(f"{name} = {v} outside [{p.lo}, {p.hi}]")
        p.value = v
        return i, p
