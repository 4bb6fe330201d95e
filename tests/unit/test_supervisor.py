"""The supervisor without a bus: recording, checkpoints, resume, run control and liveliness."""

import json
import logging

import numpy as np

from bus_schemas import Header, RunControl, keys
from swarmrt.config import load_config
from swarmrt.run.runlog import read_ticks_csv
from swarmrt.run.supervisor import Supervisor
from swarmrt.runcontrol import ControlSource, trusted_control

HOVER = ["duration_s=2", "scenario.name=triangle-hover", "scenario.params.d_ref=1.5"]


def feed(sup, ks, skip_uav=None):
    """States of ticks ``ks``: every UAV 10 cm below its reference (formation exact)."""
    dt = sup.cfg.nmpc.dt
    for k in ks:
        ref = sup._ref(np.array([k * dt]))[0]
        for i in range(sup.M):
            if (k, i) != skip_uav:
                sup.rec.add(k, i, k * dt, ref[i] + np.array([0.0, 0.0, -0.1]))
        sup.rec.advance()


def ctrl(event, src="sim", pid=100, k=0):
    return RunControl(header=Header(src=src, seq=0, stamp=0.0), event=event, k=k, t=0.0, pid=pid)


def test_supervisor_writes_metrics_even_without_any_tick(tmp_path):
    sup = Supervisor(load_config(None, ["duration_s=1"]), bus=None, out_dir=tmp_path)
    assert sup._write(decode_errors=3, wall_s=0.5) == 4  # incomplete
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["decode_errors"] == 3 and m["ticks_recorded"] == 0 and m["tracking_rmse_m"] is None
    assert m["status"] == "aborted" and m["verdict"] == "incomplete"
    assert not (tmp_path / "distances.png").exists()


def test_supervisor_metrics_from_recorded_states(tmp_path):
    cfg = load_config(None, HOVER)
    sup = Supervisor(cfg, bus=None, out_dir=tmp_path)
    feed(sup, range(sup.K))
    sup._control(ctrl("start"))
    sup._control(ctrl("done", k=sup.K))
    sup._write(decode_errors=0, wall_s=1.0)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert abs(m["tracking_rmse_m"] - 0.1) < 1e-9 and m["formation_rmse_m"] < 1e-9
    assert abs(m["min_separation_m"] - 1.5) < 1e-9
    assert m["status"] == "complete" and m["ticks_recorded"] == sup.K
    assert m["verdict"] == "incomplete" and "no final report" in m["verdict_reason"]  # no agent reported
    assert (tmp_path / "trajectories_3d.png").stat().st_size > 0
    ticks = read_ticks_csv(tmp_path / "ticks.csv")
    assert ticks.t.size == sup.K and np.isfinite(ticks.pos).all()


def test_ticks_are_on_disk_after_a_flush_and_checkpoints_say_running(tmp_path):
    sup = Supervisor(load_config(None, HOVER), bus=None, out_dir=tmp_path)
    feed(sup, range(15))
    assert read_ticks_csv(tmp_path / "ticks.csv").t.size == 0  # buffered
    sup.rec.flush()
    assert read_ticks_csv(tmp_path / "ticks.csv").t.size == 15
    m = sup._checkpoint("running")
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["status"] == m["status"] == "running" and on_disk["ticks_recorded"] == 15
    assert on_disk["verdict"] == "incomplete" and "still going" in on_disk["verdict_reason"]


def test_a_lost_state_becomes_a_nan_row_once_newer_ticks_arrive(tmp_path):
    sup = Supervisor(load_config(None, HOVER), bus=None, out_dir=tmp_path)
    feed(sup, range(5), skip_uav=(2, 1))
    assert sup.rec.next_k == 2  # waiting for UAV 1's state of tick 2
    feed(sup, range(5, 15))  # 0.5 s newer: given up on
    assert sup.rec.next_k == 15 and sup.rec.partial_ticks == 1
    sup.rec.flush()
    ticks = read_ticks_csv(tmp_path / "ticks.csv")
    assert ticks.t.size == 15 and np.isnan(ticks.pos[2, 1]).all() and np.isfinite(ticks.pos[2, 0]).all()


def test_a_restarted_supervisor_resumes_the_same_folder(tmp_path):
    cfg = load_config(None, HOVER)
    first = Supervisor(cfg, bus=None, out_dir=tmp_path)
    first._control(ctrl("start", pid=4321))
    feed(first, range(20))
    first.rec.flush()
    first._checkpoint("running")
    with open(tmp_path / "ticks.csv", "a") as f:
        f.write("1.0,2.0,3")  # it was killed inside a write
    del first  # kill -9: nothing else is written

    again = Supervisor(cfg, bus=None, out_dir=tmp_path)
    assert again.rec.resumed == 20 and again.rec.live.ticks == 20
    assert again.ctrl.pid == 4321  # the sim's pid, from the checkpoint
    feed(again, range(30, again.K))  # ticks 20..29 passed while no supervisor ran
    again._control(ctrl("done", pid=4321, k=again.K))
    again._write(decode_errors=0, wall_s=1.0)
    ticks = read_ticks_csv(tmp_path / "ticks.csv")  # strict: the half line is gone
    assert ticks.t.size == again.K and np.isnan(ticks.pos[20:30]).all()
    np.testing.assert_allclose(ticks.t, cfg.nmpc.dt * np.arange(again.K))  # the gap's rows are dated
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["ticks_recorded"] == again.K - 10 and m["supervisor_restarts"] == 1
    assert m["status"] == "complete" and "10 of 40 ticks missing" in m["verdict_reason"]


def test_only_the_sims_run_control_is_obeyed(tmp_path, caplog):
    sup = Supervisor(load_config(None, HOVER), bus=None, out_dir=tmp_path)
    with caplog.at_level(logging.WARNING, logger="swarmrt.runcontrol"):
        sup._control(ctrl("done", src="uav1", pid=7))  # forged: wrong sender
        assert sup.done_at is None
        sup._control(ctrl("start", pid=100))
        assert sup.sim_pid == 100
        sup._control(ctrl("done", pid=999, k=sup.K))  # forged: right name, not the sim's pid
        assert sup.done_at is None and sup.ctrl.rejected == 2
        sup._control(ctrl("done", pid=100, k=sup.K))
        assert sup.done_at is not None
    text = caplog.text
    assert "header.src 'uav1' is not 'sim'" in text and "pid 999 is not the sim's (100)" in text
    m = sup._checkpoint("running")
    assert m["control_rejected"] == 2 and len(m["control_rejected_reasons"]) == 2


def test_trusted_control_without_a_start_goes_by_the_source():
    exp = ControlSource()
    assert trusted_control(ctrl("done", pid=5), exp) and exp.pid is None  # a process that missed 'start'
    assert not trusted_control(ctrl("done", src="launcherX"), exp)
    assert ControlSource(pid=5).pid == 5 and not trusted_control(ctrl("start", pid=6), ControlSource(pid=5))


def test_agents_are_counted_by_liveliness(tmp_path, caplog):
    cfg = load_config(None, HOVER)
    sup = Supervisor(cfg, bus=None, out_dir=tmp_path)
    sw = cfg.swarm
    everyone = {keys.alive(sw, "agent", f"uav{i}") for i in range(3)} | {keys.alive(sw, "sim", "sim")}
    everyone |= {keys.alive(sw, "ready", "uav0"), keys.alive(sw, "supervisor", "supervisor")}
    with caplog.at_level(logging.INFO, logger="swarmrt.run.supervisor"):
        sup._liveliness(everyone)
        assert sup.alive == {0, 1, 2} and sup.sim_alive and "agents alive 3/3" in sup._agents_line()
        sup._liveliness(everyone - {keys.alive(sw, "agent", "uav1")})
        assert "agents alive 2/3" in sup._agents_line()
        sup._liveliness(everyone)
    assert "uav1 is gone" in caplog.text and "uav1 is back" in caplog.text
    assert [e["event"] for e in sup.events if e["who"] == "uav1"] == ["up", "gone", "back"]
