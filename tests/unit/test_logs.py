"""swarmrt.logs: the line format (wall time + sim time), levels, set_sim_time, one handler; --log-level on
the entry points and its way from ``swarmrt run`` to every child; the sim logs transitions, not ticks."""

from __future__ import annotations

import argparse
import logging
import re
from pathlib import Path

import pytest

from swarmrt import logs

ROOT = Path(__file__).resolve().parents[2]
# wall time, sim time, level, logger, role (optional), message
LINE = re.compile(r"^\d\d:\d\d:\d\d\.\d{3} t=(\S+) (\w+) +([\w.]+)(?: ([^\s:]+))?: (.*)$")


@pytest.fixture(autouse=True)
def _restore_logging():
    """Every test here changes process-wide logging state: put it back."""
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    pkg = {p: logging.getLogger(p).level for p in (*logs.PACKAGES, "matplotlib")}
    old_level, old_t = logs._level, logs.clock.t
    yield
    root.handlers[:] = handlers
    root.setLevel(level)
    for p, lv in pkg.items():
        logging.getLogger(p).setLevel(lv)
    logs._level, logs.clock.t = old_level, old_t


def _lines(capsys) -> list[str]:
    return [ln for ln in capsys.readouterr().err.splitlines() if ln]


def test_line_has_wall_time_sim_time_level_logger_role(capsys):
    logs.setup("INFO", role="uav0")
    log = logging.getLogger("agents.drone")
    logs.set_sim_time(None)
    log.info("before the first tick")
    logs.set_sim_time(12.345)
    log.info("mode %s -> %s (%s)", "fly", "hold", "ModeRequest")
    first, second = _lines(capsys)
    assert LINE.match(first).group(1) == "-"
    assert re.match(
        r"^\d\d:\d\d:\d\d\.\d{3} t=12\.35 INFO  agents\.drone uav0: mode fly -> hold \(ModeRequest\)$", second
    )


def test_no_role_and_multiline_message(capsys):
    logs.setup("INFO")
    logs.set_sim_time(0.0)
    logging.getLogger("swarmrt.run.launch").warning("child died; last lines:\na\nb")
    out = _lines(capsys)
    assert re.match(r"^\S+ t=0\.00 WARNING swarmrt\.run\.launch: child died; last lines:$", out[0])
    assert out[1:] == ["a", "b"]


def test_set_sim_time_is_an_attribute_and_read_only_when_emitting(capsys, monkeypatch):
    logs.setup("WARNING")
    logs.set_sim_time(3.5)
    assert logs.clock.t == 3.5
    logs.clock.t = 4.0  # the hot-loop spelling
    calls = []
    real = logs.SimTimeFilter.filter
    monkeypatch.setattr(logs.SimTimeFilter, "filter", lambda self, r: calls.append(r) or real(self, r))
    log = logging.getLogger("agents.drone")
    for _ in range(100):
        log.info("not emitted at WARNING")
        log.debug("nor this")
    assert calls == [] and _lines(capsys) == []
    log.warning("emitted")
    assert len(calls) == 1 and "t=4.00 WARNING" in _lines(capsys)[0]


@pytest.mark.parametrize(
    "level,expect",
    [
        ("DEBUG", ["debug", "info", "warning", "error"]),
        ("info", ["info", "warning", "error"]),
        ("WARNING", ["warning", "error"]),
        ("ERROR", ["error"]),
    ],
)
def test_level_filtering(capsys, level, expect):
    logs.setup(level, role="sim")
    log = logging.getLogger("sim.core")
    for name in ("debug", "info", "warning", "error"):
        getattr(log, name)(name)
    got = [LINE.match(ln).group(5) for ln in _lines(capsys)]
    assert got == expect
    assert logs.current_level() == level.upper()


def test_third_party_loggers_stay_at_warning_in_a_debug_run(capsys):
    logs.setup("DEBUG")
    third = logging.getLogger("matplotlib.font_manager")
    third.debug("font search noise")
    third.info("more noise")
    third.warning("a real warning")
    logging.getLogger("bus_schemas").debug("ours")
    got = [LINE.match(ln).group(5) for ln in _lines(capsys)]
    assert got == ["a real warning", "ours"]


def test_setup_twice_installs_one_handler(capsys):
    logs.setup("INFO", role="a")
    logs.setup("DEBUG", role="b")
    ours = [h for h in logging.getLogger().handlers if getattr(h, "_swarmrt", False)]
    assert len(ours) == 1
    logging.getLogger("sim").info("once")
    lines = _lines(capsys)
    assert len(lines) == 1 and " sim b: once" in lines[0]


def test_handler_follows_a_replaced_stderr(capsys):
    logs.setup("INFO")  # installed once; capsys's stderr is looked up at each emit
    logging.getLogger("swarmrt").info("seen")
    assert "seen" in capsys.readouterr().err


def test_parse_level_and_argument():
    assert logs.parse_level("debug") == logging.DEBUG and logs.parse_level(logging.ERROR) == logging.ERROR
    with pytest.raises(ValueError, match="DEBUG, INFO, WARNING, ERROR"):
        logs.parse_level("LOUD")
    p = argparse.ArgumentParser()
    logs.add_argument(p)
    assert (
        p.parse_args([]).log_level == "INFO" and p.parse_args(["--log-level", "debug"]).log_level == "DEBUG"
    )
    with pytest.raises(SystemExit):
        p.parse_args(["--log-level", "LOUD"])


def test_process_entry_points_take_log_level(capsys):
    from swarmrt.procargs import add_common, resolve

    p = argparse.ArgumentParser()
    add_common(p)
    ns = p.parse_args(["--config", str(ROOT / "deploy/configs/local_sim.yaml"), "--log-level", "WARNING"])
    resolve(ns, role="uav1")
    assert logs.current_level() == "WARNING"
    logging.getLogger("agents.process").warning("hello")
    assert " agents.process uav1: hello" in capsys.readouterr().err


def test_launcher_passes_the_level_to_every_child(tmp_path, monkeypatch):
    from swarmrt.config import load_config
    from swarmrt.run import launch

    cmds: list[list[str]] = []

    class FakeProc:
        pid = 1

        def __init__(self, cmd, **kw):
            cmds.append(cmd)

    monkeypatch.setattr(launch.subprocess, "Popen", FakeProc)
    cfg = load_config(None, [])
    launch.Launcher(cfg, tmp_path / "a", log_level="DEBUG").start()
    assert len(cmds) == cfg.n_uav + 2
    assert all(c[c.index("--log-level") + 1] == "DEBUG" for c in cmds)
    cmds.clear()
    logs.setup("ERROR")  # default: this process's level
    launch.Launcher(cfg, tmp_path / "b").start()
    assert all(c[c.index("--log-level") + 1] == "ERROR" for c in cmds)


@pytest.mark.parametrize(
    "argv,level",
    [
        (["run", "CFG", "--log-level", "debug"], "DEBUG"),
        (["--log-level", "WARNING", "run", "CFG"], "WARNING"),
        (["run", "CFG"], "INFO"),
        (["demo", "--log-level", "ERROR"], "ERROR"),
    ],
)
def test_swarmrt_run_log_level_reaches_the_launcher(tmp_path, monkeypatch, argv, level):
    from swarmrt.cli import main
    from swarmrt.run import launch

    got = {}
    monkeypatch.setattr(launch, "run", lambda cfg, out, log_level=None: got.update(level=log_level) or 0)
    cfg = str(ROOT / "deploy/configs/local_sim.yaml")
    assert main([cfg if a == "CFG" else a for a in argv] + ["--out", str(tmp_path)]) == 0
    assert got["level"] == level and logs.current_level() == level


def test_sim_logs_hold_and_failsafe_transitions_not_ticks(caplog, failsafe_sim):
    sim, push = failsafe_sim

    def every():
        return {i: push(sim.k, i) for i in range(sim.n_uav)}

    def others():
        return {i: push(sim.k, i) for i in range(1, sim.n_uav)}

    with caplog.at_level(logging.DEBUG, logger="sim"):
        sim.step(every())
        sim.step(others())  # tick 1: held
        sim.step(every())  # back
        for _ in range(20):  # held, then the failsafe for 18 ticks
            sim.step(others())
        for _ in range(5):
            sim.step(every())  # released once
    msgs = [(r.levelname, r.getMessage()) for r in caplog.records if r.name == "sim.core"]
    assert len(msgs) == 5 and msgs[:3] == [
        ("INFO", "uav0: no command for tick 1, holding its last"),
        ("INFO", "uav0: commands back at tick 2 after 1 held ticks"),
        ("INFO", "uav0: no command for tick 3, holding its last"),
    ]
    (lv3, m3), (lv4, m4) = msgs[3:]
    assert lv3 == "WARNING" and m3.startswith(
        "uav0: no command for 3 ticks (0.15 s): position-hold failsafe engaged"
    )
    assert lv4 == "INFO" and m4.startswith(
        "uav0: commands back at tick 23 after 20 missing ticks: failsafe released"
    )
