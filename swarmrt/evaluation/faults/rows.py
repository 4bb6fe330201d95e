"""One row of ``swarmrt eval faults``: what was done, how to redo it, what must hold, what was measured.

``measured`` holds numbers only (or null where a number could not be measured, which fails the row);
``pass`` is whether ``criterion`` held for them. ``skipped`` rows (e.g. the network-namespace row without root)
carry their reason in ``note`` and count as passing only in the sense that nothing was measured: ``all_pass``
of the table is over the rows that ran, and the skips are listed next to it.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

CIRCLE = [
    "scenario.name=triangle-circle",
    "scenario.params.d_ref=1.5",
    "scenario.params.speed=2.0",
    "scenario.params.radius=6.0",
]
"""The fault table's scenario: 3 UAVs in a triangle (d_ref 1.5 m) on a 6 m circle at 2 m/s (config overrides)."""


def redo_command(group: str, quick: bool) -> str:
    """The command that redoes one group of rows (a row's ``command``)."""
    return f"swarmrt eval faults --only {group}{' --quick' if quick else ''}"


class FaultRow(BaseModel):
    """A fault-table row (the JSON contract: ``fault``, ``command``, ``criterion``, ``measured``, ``pass``)."""

    model_config = ConfigDict(frozen=True, extra="forbid", populate_by_name=True)

    fault: str
    command: str
    criterion: str
    measured: dict[str, float | int | None]
    passed: bool = Field(alias="pass")
    skipped: bool = False
    note: str = ""

    def to_json(self) -> dict:
        return self.model_dump(by_alias=True)


def skipped_row(fault: str, command: str, criterion: str, why: str) -> FaultRow:
    """A row that could not run here (``pass`` false, ``skipped`` true, the reason in ``note``)."""
    return FaultRow(fault=fault, command=command, criterion=criterion, measured={}, passed=False, skipped=True,
                    note=why)  # fmt: skip
