"""The lab in network namespaces, brought up by the lines of ``deploy/README.md``: a ground station and three
drones on a bridge, every role started from its systemd unit's ``ExecStart``, over mTLS with the generated ACL.

Topology (every namespace is new and private to the test; the host's namespace gets no interface, address or
route, so no packet leaves the lab)::

    netns <p>-gs: lo, br0 10.214.0.1/24 (bridge) -- vd0, vd1, vd2 (veth ends)
    netns <p>-d<i>: lo, eth0 10.214.0.1<i>/24 (the other end of vd<i>)

The README's blocks marked ``<!-- lab: NAME -->`` are run line by line, with the substitutions its section
"The lab as a test" lists (and only those: :data:`SUBS`, ``sudo`` dropped, ``systemctl`` read as the unit's
``ExecStart``, ``journalctl`` not run). Checked: a drone whose drop-in changes one config key is refused
before take-off (agent and sim exit 5, naming the key); a client without a certificate, in a drone's
namespace, cannot open a session; the README's ``status`` line sees every process with one fingerprint; the
lab scenario flies to the end through a router restart. Needs root (``ip netns``): skipped otherwise. Every
process in the namespaces is killed and every namespace deleted in ``finally``.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "deploy" / "README.md"
UNITS = ROOT / "deploy" / "systemd"
GS_IP = "10.214.0.1"
ROUTER = f"tls/{GS_IP}:7448"
RUN_ARGS = "--set duration_s=12 --set sim.startup_timeout_s=60 --set supervisor.final_timeout_s=5"
BLOCK = re.compile(r"^<!-- lab: (\S+) -->\n```bash\n(.*?)^```", re.M | re.S)

pytestmark = [
    pytest.mark.integration,
    pytest.mark.skipif(
        os.geteuid() != 0 or shutil.which("ip") is None, reason="needs root and iproute2 (ip netns)"
    ),
]


def readme_blocks() -> dict[str, list[str]]:
    """The README's lab blocks: name -> logical lines (backslash continuations joined)."""
    out = {}
    for name, body in BLOCK.findall(README.read_text()):
        out[name] = body.replace("\\\n", " ").splitlines()
    return out


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def _build(prefix: str) -> list[str]:
    gs, drones = f"{prefix}-gs", [f"{prefix}-d{i}" for i in range(3)]
    made = []
    for ns in (gs, *drones):
        _ip("netns", "add", ns)
        made.append(ns)
        _ip("-n", ns, "link", "set", "lo", "up")
    _ip("-n", gs, "link", "add", "br0", "type", "bridge")
    _ip("-n", gs, "addr", "add", f"{GS_IP}/24", "dev", "br0")
    _ip("-n", gs, "link", "set", "br0", "up")
    for i, ns in enumerate(drones):
        _ip("-n", gs, "link", "add", f"vd{i}", "type", "veth", "peer", "name", "eth0", "netns", ns)
        _ip("-n", gs, "link", "set", f"vd{i}", "master", "br0", "up")
        _ip("-n", ns, "addr", "add", f"10.214.0.1{i + 1}/24", "dev", "eth0")
        _ip("-n", ns, "link", "set", "eth0", "up")
    return made


def _unit(path: Path) -> tuple[str, dict[str, str], str]:
    """A unit file's ``ExecStart``, ``Environment`` and ``WorkingDirectory``."""
    exec_start, env, cwd = "", {}, "/"
    for line in path.read_text().splitlines():
        key, _, val = line.partition("=")
        if key == "ExecStart":
            exec_start = val
        elif key == "WorkingDirectory":
            cwd = val
        elif key == "Environment":
            for item in shlex.split(val):
                k, _, v = item.partition("=")
                env[k] = v
    return exec_start, env, cwd


def _systemd_expand(cmd: str, instance: str, env: dict[str, str]) -> str:
    """Specifiers (``%i``, ``%%``), then variables (``${X}``, ``$X``, ``$$`` for a literal ``$``)."""
    cmd = re.sub(r"%(.)", lambda m: {"i": instance, "%": "%"}[m[1]], cmd)
    cmd = cmd.replace("$$", "\0")
    cmd = re.sub(r"\$\{(\w+)\}|\$(\w+)", lambda m: env.get(m[1] or m[2], ""), cmd)
    return cmd.replace("\0", "$")


class Lab:
    """The namespaces' processes, the README's lines with the test's substitutions, and the units."""

    def __init__(self, prefix: str, tmp: Path) -> None:
        self.prefix, self.tmp = prefix, tmp
        self.etc, self.var = tmp / "etc" / "swarmrt", tmp / "var" / "lib" / "swarmrt"
        wrapper = tmp / "bin" / "swarmrt"  # the checkout's entry point, whatever installed it
        wrapper.parent.mkdir(parents=True)
        wrapper.write_text(f'#!/bin/sh\nexec {shlex.quote(sys.executable)} -m swarmrt.cli "$@"\n')
        wrapper.chmod(0o755)
        self.subs = [  # the README's section "The lab as a test" lists these
            ("/opt/swarmrt/.venv/bin/swarmrt", str(wrapper)),
            ("/opt/swarmrt", str(ROOT)),
            ("/etc/swarmrt", str(self.etc)),
            ("/var/lib/swarmrt", str(self.var)),
            ("192.168.1.10", GS_IP),
        ]
        self.procs: dict[str, subprocess.Popen] = {}
        self.logs: dict[str, Path] = {}
        self.starts = 0

    def sub(self, text: str) -> str:
        for a, b in self.subs:
            text = text.replace(a, b)
        return text

    def ns(self, short: str) -> str:
        return f"{self.prefix}-{short}"

    def run_block(self, lines: list[str], ns: str, instance: str = "0", args: str = RUN_ARGS):
        """Run one README block in namespace ``ns``: shell lines as one bash script, ``systemctl`` lines as
        their units; returns the shell part's CompletedProcess (None if it had none)."""
        shell: list[str] = []
        for raw in lines:
            line = self.sub(raw).replace("sudo ", "")
            words = line.split("#", 1)[0].split()
            if words[:1] == ["journalctl"]:
                continue
            if words[:1] == ["systemctl"]:
                unit = words[-1].replace("@0", f"@{instance}")
                if words[1] == "restart":
                    self.stop([unit])
                self.start_unit(unit, ns, args)
                continue
            shell.append(line)
        if not shell:
            return None
        return subprocess.run(["ip", "netns", "exec", self.ns(ns), "bash", "-euo", "pipefail", "-c",
                               "\n".join(shell)], cwd=ROOT, capture_output=True, text=True, timeout=120)  # fmt: skip

    def start_unit(self, unit: str, ns: str, args: str) -> None:
        """What ``systemctl start unit`` does here: its ExecStart in namespace ``ns``, stderr to a log."""
        base, _, inst = unit.partition("@")
        exec_start, env, cwd = _unit(UNITS / (f"{base}@.service" if inst else f"{base}.service"))
        env["SWARMRT_ARGS"] = args  # the drop-in of "Overrides for a run"
        argv = shlex.split(self.sub(_systemd_expand(exec_start, inst, env)))
        self.starts += 1
        log = self.tmp / f"{unit}.{self.starts}.log"
        with open(log, "wb") as fh:
            self.procs[unit] = subprocess.Popen(["ip", "netns", "exec", self.ns(ns), *argv], cwd=self.sub(cwd),
                                                env={**os.environ, **env}, stdout=fh, stderr=subprocess.STDOUT,
                                                stdin=subprocess.DEVNULL)  # fmt: skip
        self.logs[unit] = log

    def log(self, unit: str) -> str:
        return self.logs[unit].read_text(errors="replace")

    def wait_line(self, unit: str, text: str, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while text not in self.log(unit):
            assert time.monotonic() < deadline and self.procs[unit].poll() is None, self.log(unit)[-2000:]
            time.sleep(0.1)

    def stop(self, units=None) -> None:
        """SIGTERM, as ``systemctl stop`` sends (``KillSignal=SIGTERM``), then SIGKILL after 10 s."""
        ps = [p for u, p in self.procs.items() if units is None or u in units]
        for p in ps:
            if p.poll() is None:
                p.terminate()
        for p in ps:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def kill_namespaces(self, made: list[str]) -> None:
        for ns in made:
            r = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True, timeout=10)
            for pid in r.stdout.split():
                try:
                    os.kill(int(pid), signal.SIGKILL)
                except (ProcessLookupError, ValueError):
                    pass
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)

    def localise_installed(self) -> None:
        """The installed YAMLs name ``/etc/swarmrt/...`` paths: point them at the test's folder."""
        for name in ("lab_wifi.yaml", "drones.yaml"):
            p = self.etc / name
            p.write_text(p.read_text().replace("/etc/swarmrt", str(self.etc)))


def _ok(r: subprocess.CompletedProcess | None) -> None:
    assert r is not None and r.returncode == 0, (r.stdout[-2000:], r.stderr[-2000:]) if r else r


def test_lab_in_namespaces_from_the_readme(tmp_path: Path) -> None:
    prefix = f"swl{os.getpid()}"
    blocks = readme_blocks()
    assert {"files", "pki", "router", "agent", "run", "status"} <= set(blocks), sorted(blocks)
    made: list[str] = []
    lab = Lab(prefix, tmp_path)
    drones = [f"d{i}" for i in range(3)]
    try:
        made = _build(prefix)
        for ns in ("gs", *drones):  # "every machine"
            _ok(lab.run_block(blocks["files"], ns))
            lab.localise_installed()
        assert f"connect: tls/{GS_IP}:7448" in (lab.etc / "drones.yaml").read_text()  # the README's sed
        _ok(lab.run_block(blocks["pki"], "gs"))
        lab.run_block(blocks["router"], "gs")
        lab.wait_line("swarmrt-router", "swarmrt router up", 30)

        # 1. a drone whose drop-in changes one key is refused before take-off, and the run does not start
        for i, ns in enumerate(drones):
            lab.run_block(blocks["agent"], ns, str(i), RUN_ARGS + (" --set nmpc.d_min=0.3" if i == 1 else ""))
        lab.run_block(blocks["run"], "gs")
        assert lab.procs["swarmrt-agent@1"].wait(timeout=90) == 5, lab.log("swarmrt-agent@1")[-2000:]
        assert lab.procs["swarmrt-sim"].wait(timeout=60) == 5, lab.log("swarmrt-sim")[-2000:]
        assert "nmpc.d_min (uav1 0.3, supervisor 0.5)" in lab.log("swarmrt-sim")
        assert "run started" not in lab.log("swarmrt-sim")
        lab.stop([u for u in lab.procs if u != "swarmrt-router"])
        runs_before = set((lab.var / "runs").iterdir())

        # 2. an outsider without a certificate, on a drone's network, gets no session
        outsider = (
            "import json, sys, zenoh\n"
            f"c = zenoh.Config.from_json5(json.dumps({{'mode': 'client', 'connect': {{'endpoints': ['{ROUTER}'],"
            " 'timeout_ms': 3000, 'exit_on_failure': True}, 'scouting': {'multicast': {'enabled': False}},"
            f" 'transport': {{'link': {{'tls': {{'root_ca_certificate': '{lab.etc / 'pki' / 'ca.pem'}'}}}}}}}}))\n"
            "try:\n    zenoh.open(c).close()\nexcept Exception as e:\n    print('refused', e); sys.exit(7)\n"
        )
        r = subprocess.run(["ip", "netns", "exec", lab.ns("d2"), sys.executable, "-c", outsider], cwd=ROOT,
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode == 7 and "refused" in r.stdout, (r.stdout, r.stderr)

        # 3. the lab scenario flies to the end through a router restart
        for i, ns in enumerate(drones):
            lab.run_block(blocks["agent"], ns, str(i))
        lab.run_block(blocks["run"], "gs")
        lab.wait_line("swarmrt-sim", "run started", 90)
        r = lab.run_block(blocks["status"], "gs")  # the operator's certificate
        _ok(r)
        assert "router up, sim up, supervisor up; agents alive 3" in r.stdout, r.stdout
        assert "DIFFERS" not in r.stdout and len(set(re.findall(r"\b[0-9a-f]{16}\b", r.stdout))) == 1, (
            r.stdout
        )
        time.sleep(3)
        lab.run_block(["sudo systemctl restart swarmrt-router"], "gs")  # README step 4
        lab.wait_line("swarmrt-router", "swarmrt router up", 30)
        units = [u for u in lab.procs if u != "swarmrt-router"]
        rcs = {u: lab.procs[u].wait(timeout=120) for u in units}
        logs = {u: lab.log(u)[-1500:] for u in units}
        # the agents and the sim fly to the end; the supervisor marks the outage's ticks missing (exit 4)
        assert rcs == {**dict.fromkeys(units, 0), "swarmrt-supervisor": 4}, logs
        (run,) = set((lab.var / "runs").iterdir()) - runs_before
        m = json.loads((run / "metrics.json").read_text())
        missing = m["ticks_expected"] - m["ticks_recorded"]
        assert m["status"] == "complete" and m["verdict_reason"] == f"{missing} of 240 ticks missing", m
        assert len(m["tick_gaps"]) == 1 and 0 < missing <= 40, m["tick_gaps"]  # one gap, at most 2 s
        assert m["min_separation_m"] >= m["d_min_m"] and m["formation_rmse_m"] <= 0.10, m
        assert m["security"]["tls"] and m["security"]["src_mismatch_dropped"] == 0, m["security"]
        assert len(m["host_clocks"]["per_uav"]) == 3 and m["host_clocks"]["worst_abs_offset_ms"] < 5
        for name, lk in m["links"].items():  # the real links over the bridge, on one clock
            real = lk["real_latency_ms"]
            assert real["clock_corrected"] and 0 < real["raw_median"] < 50, (
                name,
                real,
            )  # one kernel: one clock
            assert abs(real["clock_correction_ms"]) <= real["clock_error_ms"] + 0.05, (name, real)
            assert 0 < lk["real_loss_frac"] <= 0.15, (name, lk)  # what the router's restart lost, really
    finally:
        lab.stop()
        lab.kill_namespaces(made)
    assert not [ns for ns in subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout.split()
                if ns.startswith(prefix)]  # fmt: skip
