"""An agent's neighbours are "gone" (avoided held where they stopped) when their liveliness token vanishes or
when their ``commanding`` token goes after it was seen (the neighbour's vehicle was lost): silence alone never
makes a neighbour gone (it flies its slot, agents/inbox.py). And an agent declares that token while it
commands and drops it when it stops."""

import threading
import time

from agents.process import AgentProcess
from bus_schemas import keys
from swarmrt.bus import TokenSwitch

SW = "t"


class FakeLive:
    def __init__(self, *names: str) -> None:
        self.names = set(names)

    def alive(self) -> set[str]:
        return set(self.names)


class FakeToken:
    def __init__(self, bus, key):
        self.bus, self.key = bus, key

    def undeclare(self):
        self.bus.declared.discard(self.key)


class FakeBus:
    def __init__(self):
        self.declared: set[str] = set()

    def declare_token(self, key):
        self.declared.add(key)
        return FakeToken(self, key)

    def token_switch(self, key):
        return TokenSwitch(self, key)


def _until(cond, timeout_s: float = 2.0) -> bool:
    end = time.monotonic() + timeout_s
    while not cond() and time.monotonic() < end:
        time.sleep(0.005)
    return cond()


def _proc(neighbours=(1, 2)) -> AgentProcess:
    p = AgentProcess.__new__(AgentProcess)  # the bookkeeping only: no agent, no session
    p.uav, p.swarm, p.bus = 0, SW, FakeBus()
    p._tokens = {j: keys.alive(SW, "agent", f"uav{j}") for j in neighbours}
    p._cmd_keys = {j: keys.alive(SW, "commanding", f"uav{j}") for j in neighbours}
    p._seen_up, p._seen_cmd, p._gone_logged, p._cmd_token = set(), set(), frozenset(), None
    return p


def test_a_neighbour_that_stops_commanding_is_gone_and_back_when_it_commands_again():
    p = _proc()
    agents = FakeLive(*p._tokens.values())
    p._cmd_live = FakeLive()  # nobody commands yet (start-up): nobody is gone
    assert p._gone(agents) == frozenset()
    p._cmd_live = FakeLive(*p._cmd_keys.values())
    assert p._gone(agents) == frozenset()
    p._cmd_live = FakeLive(p._cmd_keys[2])  # neighbour 1 lost its vehicle: its token went
    assert p._gone(agents) == {1}
    p._cmd_live = FakeLive(*p._cmd_keys.values())  # commanding again
    assert p._gone(agents) == frozenset()
    agents.names.discard(p._tokens[2])  # neighbour 2's agent died
    assert p._gone(agents) == {2}


def test_the_agent_holds_its_commanding_token_only_while_commanding():
    p = _proc()
    mine = keys.alive(SW, "commanding", "uav0")
    p._commanding(True)
    p._commanding(True)  # idempotent
    assert _until(lambda: p.bus.declared == {mine})
    p._commanding(False)
    assert _until(lambda: p.bus.declared == set())
    p._commanding(False)
    p._commanding(True)
    assert _until(lambda: p.bus.declared == {mine})
    p._cmd_token.close()
    assert _until(lambda: p.bus.declared == set())  # closing undeclares


class StuckBus(FakeBus):
    """A session whose declarations wait on a congested peer (zenoh's blocking declarations)."""

    def __init__(self):
        super().__init__()
        self.release = threading.Event()

    def declare_token(self, key):
        self.release.wait(5.0)
        return super().declare_token(key)


def test_switching_the_token_never_waits_on_the_network():
    bus = StuckBus()
    sw = TokenSwitch(bus, "t/alive/commanding/uav0")
    t0 = time.monotonic()
    for on in (True, False, True):
        sw.set(on)
    assert time.monotonic() - t0 < 0.05 and sw.on  # the control loop goes on at once
    assert bus.declared == set()  # still stuck in the declaration
    bus.release.set()
    assert _until(lambda: bus.declared == {"t/alive/commanding/uav0"})
    sw.set(False)
    assert _until(lambda: bus.declared == set())
    sw.close()
