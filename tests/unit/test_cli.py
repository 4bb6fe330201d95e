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


def test_help_lists_report_and_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["--help"])
    out = capsys.readouterr().out
    assert "report" in out and "3 safety_violation" in out
    with pytest.raises(SystemExit):
        main(["run", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "3 verdict safety_violation" in out and "4 verdict incomplete" in out


def test_d_ref_below_d_min_and_margin_is_refused_naming_the_keys(capsys):
    assert main(["demo", "--set", "scenario.params.d_ref=0.4"]) == 2
    err = capsys.readouterr().err
    assert "scenario.params.d_ref: 0.4 m" in err and "is below nmpc.d_min + nmpc.sep_margin = 0.55 m" in err
    assert main(["demo", "--set", "nmpc.d_min=1.6"]) == 2  # the default formation (1.5 m) against d_min
    assert "nmpc.d_min + nmpc.sep_margin = 1.65 m" in capsys.readouterr().err
