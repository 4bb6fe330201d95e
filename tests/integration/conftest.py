"""Fixtures that run the real processes (sim, agents, supervisor) over zenoh on loopback.

Every launcher is stopped in a finalizer, so no process outlives a test, even a failing one.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from swarmrt.config import load_config
from swarmrt.evaluation.faults.procs import BASE as FAULT_BASE
from swarmrt.run.launch import Launcher

BASE = ["duration_s=6.0", *FAULT_BASE]  # the fault table's 3-UAV circle, 6 s


def children_alive(launcher: Launcher) -> list[int]:
    return [c.proc.pid for c in launcher.children if c.proc.poll() is None]


def pid_exists(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()


@pytest.fixture
def launch(tmp_path):
    """``launch(*overrides, start=True) -> (launcher, cfg, out)``; every launcher is torn down at the end."""
    made: list[Launcher] = []

    def make(*overrides: str, start: bool = True):
        cfg = load_config(None, [*BASE, *overrides])
        out = tmp_path / f"run{len(made)}"
        launcher = Launcher(cfg, out)
        made.append(launcher)
        if start:
            launcher.start()
        return launcher, cfg, out

    yield make
    for launcher in made:
        launcher.stop(grace_s=3.0)
        assert not children_alive(launcher), "orphan processes after the test"


def _diagnosis(row, run: Path) -> str:
    """What a failed fault row shows: its note, every measured number on a line of its own, and the warnings of
    the run's logs under ``run`` (pytest's one-line dict repr cut the measured numbers a CI failure needed)."""
    lines = [row.note, *(f"  {k} = {v}" for k, v in sorted(row.measured.items()))]
    for log in sorted((run / "logs").glob("*.log")) if (run / "logs").is_dir() else []:
        warn = [
            ln for ln in log.read_text(errors="replace").splitlines() if " WARNING " in ln or " ERROR " in ln
        ]
        lines += [f"{log.name}: {len(warn)} warnings/errors", *warn[-12:]]
    return "\n".join(lines)


@pytest.fixture
def diagnose():
    """``diagnose(row, run_dir) -> str``: a failed row's numbers and its run's log warnings, for an assert."""
    return _diagnosis


@pytest.fixture
def rerun_once(capsys):
    """``rerun_once(make, ok, work, name) -> (row, run_dir)``: ``make(work)`` a fault row and, when ``ok(row)`` is
    false but the row's ``safety_ok`` is set, once more under ``work/rerun`` (the first run's numbers printed).
    zenoh 1.10's peer sessions can freeze for seconds while one peer's link is congested (zenoh issue #2581,
    docs/FAULTS.md); a safety failure (separation, a failsafe of the others, a refused setpoint) never reruns."""

    def run(make, ok, work: Path, name: str):
        row = make(work)
        if not ok(row) and row.measured["safety_ok"]:
            with capsys.disabled():
                print(f"\n{name}: first run failed, rerunning once:\n{_diagnosis(row, work / name)}")
            work = work / "rerun"
            work.mkdir()
            row = make(work)
        return row, work / name

    return run
