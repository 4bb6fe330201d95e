"""Every long command (dataset generation, training, ``eval``, ``bench``) says in its ``--help`` how long it
takes on the 2-core machine; the commands are found by walking the CLI's parsers, so a new bench or eval
without a stated duration fails here."""

from __future__ import annotations

import argparse
import io
import re
import sys

import pytest

from swarmrt.cli import TRAINERS, build_parser, main

DURATION = re.compile(r"(\babout|~|≈)\s*\d[\d.,]*(\s*[–-]\s*\d[\d.,]*)?\s*(s|min|minutes|h|hours)\b")
MACHINE = re.compile(r"2-core|2 cores")
LONG = ("bench", "eval", "train")


def _leaves(p: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    subs = [a for a in p._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield path, p
    for a in subs:
        for name, sp in a.choices.items():
            yield from _leaves(sp, (*path, name))


def long_commands() -> list[tuple[str, ...]]:
    """``bench *``, ``eval *``, ``train *`` and ``dataset generate``, from the parsers themselves."""
    found = [
        path for path, _ in _leaves(build_parser()) if path[0] in LONG or path == ("dataset", "generate")
    ]
    return sorted(set(found) | {("train", t) for t in TRAINERS})


def _help(path: tuple[str, ...], capsys) -> str:
    with pytest.raises(SystemExit) as e:
        main([*path, "--help"])
    assert e.value.code == 0
    return " ".join(capsys.readouterr().out.split())


def test_the_walk_finds_every_long_command():
    cmds = long_commands()
    assert {("dataset", "generate"), ("eval", "faults"), ("bench", "nmpc"), ("train", "predictor")} <= set(
        cmds
    )
    assert sum(c[0] == "bench" for c in cmds) >= 5 and sum(c[0] == "eval" for c in cmds) >= 7


@pytest.mark.parametrize("path", long_commands(), ids=" ".join)
def test_every_long_command_says_how_long_it_takes_on_two_cores(path, capsys):
    text = _help(path, capsys)
    assert DURATION.search(text), f"`swarmrt {' '.join(path)} --help` states no duration"
    assert MACHINE.search(text), f"`swarmrt {' '.join(path)} --help` does not name the 2-core machine"


def test_the_check_catches_a_help_without_a_duration():
    assert not DURATION.search("usage: swarmrt bench foo [--json F] benchmark of foo, takes a while")
    assert DURATION.search("takes about 1.5 min on the 2-core machine") and DURATION.search(
        "~15 min on 2 cores"
    )


class _Tty(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_a_bar_with_an_eta_on_a_terminal_and_none_otherwise(capsys, monkeypatch):
    bus = ["bench", "bus", "--transports", "udp,udp", "--samples", "3", "--max-samples", "3", "--flood", "20"]
    main(bus)
    assert "bench bus" not in capsys.readouterr().err  # stderr is not a terminal: no bar
    tty = _Tty()
    monkeypatch.setattr(sys, "stderr", tty)
    main(bus)
    bar = tty.getvalue()
    assert "bench bus: 100%" in bar and "2/2" in bar and "<00:00" in bar  # done, count, elapsed<remaining
