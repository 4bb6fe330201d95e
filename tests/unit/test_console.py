"""The console commands' wiring (swarmrt.run.console, swarmrt.cli) and the systemd units that use them."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from swarmrt import cli
from swarmrt.run import console

ROOT = Path(__file__).resolve().parents[2]
UNITS = ROOT / "deploy" / "systemd"


def _help(capsys, argv: list[str]) -> str:
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code == 0
    return capsys.readouterr().out


@pytest.mark.parametrize(
    ("argv", "says"),
    [
        (["agent", "--help"], "fingerprint against the supervisor's"),
        (["sim", "--help"], "exits 5 (refused)"),
        (["sim", "--standalone", "--help"], "MAVLink autopilots"),
        (["supervisor", "--help"], "reference of the swarm's config"),
        (["router", "--help"], "ground-station zenoh router"),
        (["status", "--help"], "who is alive"),
        (["estop", "--help"], "latches in every agent"),
        (["mode", "--help"], "ModeRequest"),
    ],
)
def test_every_command_explains_itself(capsys, argv, says):
    out = _help(capsys, argv)
    assert f"usage: swarmrt {argv[0]}" in out and says in " ".join(out.split()), out


def test_top_level_help_lists_the_console():
    parser = cli.build_parser()
    text = parser.format_help()
    for name in ("agent", "sim", "supervisor", "router", "status", "estop", "mode"):
        assert name in text
    assert console.is_role_command(["sim", "--config", "x"]) and not console.is_role_command(
        ["sim", "--standalone", "--config", "x"]
    )


def test_a_role_command_takes_the_roles_arguments(capsys):
    with pytest.raises(SystemExit) as exc:
        cli.main(["agent", "--config", "x.yaml"])  # --id missing
    assert exc.value.code == 2 and "--id" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(["agent", "--id", "0", "--config", "/nonexistent.yaml"])
    assert exc.value.code == 2 and "config file not found: /nonexistent.yaml" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exc:
        cli.main(
            [
                "agent",
                "--id",
                "5",
                "--config",
                "deploy/configs/lab_wifi.yaml",
                "--drone-file",
                "deploy/drones.yaml",
            ]
        )
    assert exc.value.code == 2 and "drones: no entry with id 5" in capsys.readouterr().err


def _exec_start(unit: Path) -> list[str]:
    line = next(ln for ln in unit.read_text().splitlines() if ln.startswith("ExecStart="))
    cmd = line.removeprefix("ExecStart=").replace("%%", "%").replace("$$", "$")
    cmd = cmd.replace("%i", "0").replace("${SWARMRT_LOG_LEVEL}", "INFO")
    argv = shlex.split(cmd)
    if argv[:2] == ["/bin/sh", "-c"]:
        argv = shlex.split(argv[2].removeprefix("exec "))
    return argv


@pytest.mark.parametrize("role", ["agent", "sim", "supervisor", "router"])
def test_every_role_has_a_unit_running_its_console_command(capsys, role):
    unit = UNITS / (f"swarmrt-{role}@.service" if role == "agent" else f"swarmrt-{role}.service")
    text = unit.read_text()
    assert "[Service]" in text and "User=swarmrt" in text and "[Install]" in text
    argv = _exec_start(unit)
    assert argv[:2] == ["/opt/swarmrt/.venv/bin/swarmrt", role], argv
    known = set(re.findall(r"--[a-z][a-z-]+", _help(capsys, [role, "--help"])))
    flags = {a for a in argv[2:] if a.startswith("--")}
    assert flags <= known, flags - known
    assert "--log-level" in flags
    if role in ("agent", "sim"):
        assert "RestartPreventExitStatus=5" in text or "Restart=no" in text  # a refused config: no loop


def test_status_table_marks_a_drifted_process_and_a_far_clock(capsys):
    from swarmrt.run.ops import print_status

    agent = {"mode": "fly", "k": 40, "t": 2.0, "tick_ms": 1.5, "deadline_misses": 0, "vehicle_lost": False,
             "plans_per_s": 40.0, "stale_neighbour_ticks": 0, "plans_dropped_injected": 0,
             "clock_offset_ms": 7.5, "clock_rtt_ms": 0.5}  # fmt: skip
    rep = {
        "swarm": "lab",
        "alive": {"supervisor": ["ready", "supervisor"], "uav0": ["agent", "ready"], "uav1": ["agent"]},
        "config": {
            "reference": "aaaa",
            "fingerprints": {"supervisor": ["aaaa"], "uav0": ["aaaa"], "uav1": ["bbbb"]},
            "differ": ["uav1"],
        },  # fmt: skip
        "agents": {"uav0": agent},
        "clock": {"warn_ms": 5.0, "here": {"offset_ms": 0.2, "rtt_ms": 0.4}},
        "formation": None,
    }
    print_status(rep)
    out, err = capsys.readouterr()
    rows = {ln.split()[0]: ln for ln in out.splitlines()[2:] if ln.strip()}
    assert "bbbb DIFFERS" in rows["uav1"] and "DIFFERS" not in rows["uav0"]
    assert "+7.50!" in rows["uav0"] and "router not seen, sim not seen, supervisor up" in out
    assert "config differs from the supervisor's: uav1" in err
