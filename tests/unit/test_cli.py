import pytest

from swarmrt.cli import build_parser, main


def test_help_lists_every_command(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for word in ("demo", "run", "bench", "faults-heavy"):
        assert word in out


def test_bench_subcommands_parse():
    p = build_parser()
    assert p.parse_args(["bench", "nmpc", "--steps", "10"]).steps == 10
    assert p.parse_args(["bench", "swarm", "--sizes", "3,10"]).sizes == [3, 10]
    assert str(p.parse_args(["bench", "bus", "--json", "x.json"]).json) == "x.json"


def test_run_with_missing_config_is_a_clear_error(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.yaml")]) == 2
    assert "config file not found" in capsys.readouterr().err


def test_demo_with_bad_override_names_the_key(capsys):
    assert main(["demo", "--set", "nmpc.horizon=2"]) == 2
    assert "nmpc.horizon" in capsys.readouterr().err
