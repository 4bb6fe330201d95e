"""One swarm config: every process announces its config fingerprint; a drifted one is refused before take-off.

The **reference is the supervisor**: it is started first (launcher, bring-up), its config is the one written
to the run folder (``config.yaml``) and the one its verdict judges (``nmpc.d_min`` for a safety violation,
the formation RMSE threshold), and it is the ground station's one process that always exists (the sim is
replaced by real autopilots in the field). Everyone compares with it:

* every process declares the liveliness token ``alive/config/<name>.<fingerprint>``
  (:func:`bus_schemas.keys.config_token`) as soon as it is up; the supervisor also repeats its
  :class:`~bus_schemas.ConfigDigest` (fingerprint + flattened config) on ``config/supervisor`` every
  :data:`BEACON_S`;
* an agent (:func:`check_against_reference`) waits for the supervisor's token before it declares *ready*;
  on a different fingerprint it reads the supervisor's digest, names the differing keys, publishes its own
  digest, keeps its token for :data:`LINGER_S` (so the sim sees it) and raises :class:`ConfigRefused`
  (the process exits :data:`EXIT_REFUSED`);
* the sim, which starts the run (``sim.server.wait_ready``), checks its own fingerprint the same way and
  starts tick 0 only when the supervisor's and every agent's tokens are there and all agree
  (:class:`SimGate`); a differing agent makes it refuse the run, naming the keys from that agent's digest.
"""

from __future__ import annotations

import json
import logging
import threading
import time

from bus_schemas import ConfigDigest, Header, keys
from swarmrt.bus import Bus
from swarmrt.config import RunConfig
from swarmrt.fingerprint import describe, fingerprint, flatten
from swarmrt.security.src import src_matches

log = logging.getLogger(__name__)
REFERENCE = "supervisor"
BEACON_S = 1.0
"""The supervisor repeats its digest this often (a late or restarted process reads it within a second)."""
DIGEST_WAIT_S = 3.0
"""How long a refusing process waits for the other side's digest to name the keys."""
LINGER_S = 1.5
"""A refused agent keeps its config token and repeats its digest this long before it exits."""
EXIT_REFUSED = 5
"""Exit code of a process refused because its config differs from the supervisor's."""


class ConfigRefused(RuntimeError):
    """The config differs from the reference's; the message names the keys where they are known."""


class Announcement:
    """Declares ``name``'s config token; with ``beacon_s`` also repeats its digest (a daemon thread)."""

    def __init__(self, bus: Bus, cfg: RunConfig, name: str, beacon_s: float | None = None) -> None:
        self.name, self.flat = name, flatten(cfg)
        self.fingerprint = fingerprint(self.flat)
        self._digest_text = json.dumps(self.flat, sort_keys=True)
        self._pub = bus.publisher(keys.config(cfg.swarm, name), block=True)
        self._seq = 0
        self.checked = False  # set by check_against_reference once it has run (matched, or no supervisor)
        self._token = bus.declare_token(keys.config_token(cfg.swarm, name, self.fingerprint))
        self._stop = threading.Event()
        self._thread = None
        if beacon_s:
            self._thread = threading.Thread(target=self._beacon, args=(beacon_s,), daemon=True)
            self._thread.start()
        log.info("config fingerprint %s", self.fingerprint)

    def put_digest(self) -> None:
        self._pub.put(
            ConfigDigest(
                header=Header(src=self.name, seq=self._seq, stamp=time.time()),
                name=self.name,
                fingerprint=self.fingerprint,
                flat=self._digest_text,
            )
        )
        self._seq += 1

    def _beacon(self, period: float) -> None:
        while not self._stop.is_set():
            self.put_digest()
            self._stop.wait(period)

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._token.undeclare()


def tokens_by_name(alive: set[str]) -> dict[str, set[str]]:
    """``{process name: {fingerprints}}`` of the config tokens among the live keys ``alive``."""
    out: dict[str, set[str]] = {}
    for key in alive:
        try:
            name, fp = keys.parse_config_token(key)
        except ValueError:
            continue
        out.setdefault(name, set()).add(fp)
    return out


def drifted(alive: set[str], ref_fp: str) -> dict[str, str]:
    """``{process name: fingerprint}`` of the live config tokens that differ from ``ref_fp``."""
    return {n: sorted(fps - {ref_fp})[0] for n, fps in tokens_by_name(alive).items() if fps - {ref_fp}}


def _flat(d: ConfigDigest) -> dict[str, str] | None:
    try:
        flat = json.loads(d.flat)
    except ValueError:
        return None
    return {str(k): str(v) for k, v in flat.items()} if isinstance(flat, dict) else None


def _await_digest(sub, name: str, fp: str, timeout: float, seen: dict | None = None) -> dict[str, str] | None:
    """The flattened config of ``name``'s digest with fingerprint ``fp`` from ``sub`` (or ``seen``, where
    every drained digest is kept by ``(name, fingerprint)``), or None after ``timeout`` [s]."""
    seen = {} if seen is None else seen
    deadline = time.monotonic() + timeout
    while True:
        for _, d, _ in sub.drain():
            seen[(d.name, d.fingerprint)] = _flat(d)
        if (name, fp) in seen:
            return seen[(name, fp)]
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        sub.wait(min(left, 0.05))


def mismatch_message(who: str, fp: str, ref_fp: str, mine: dict | None, ref: dict | None) -> str:
    """One line naming the differing keys (``mine``/``ref``: the flattened configs, None where unknown)."""
    if mine is not None and ref is not None:
        what = describe(mine, ref, who, REFERENCE)
    elif mine is None:
        what = f"{who}'s digest did not arrive: its log names the keys"
    else:
        what = "the supervisor's digest did not arrive: the keys cannot be named here"
    return f"{who}'s config (fingerprint {fp}) differs from the supervisor's ({ref_fp}): {what}"


def check_against_reference(bus: Bus, ann: Announcement, swarm: str, timeout_s: float, stop=None) -> bool:
    """Waits up to ``timeout_s`` for the supervisor's config token. True: same fingerprint; False: no
    supervisor seen (logged; the sim will not start without one). Raises :class:`ConfigRefused` (after
    publishing this process's digest for :data:`LINGER_S`) when the fingerprints differ."""
    live = bus.liveliness(keys.all_alive(swarm, "config"))
    digests = bus.subscribe(keys.config(swarm, REFERENCE), ConfigDigest, capacity=8, check=src_matches)
    try:
        deadline = time.monotonic() + timeout_s
        while not (ref := tokens_by_name(live.alive()).get(REFERENCE)):
            if time.monotonic() > deadline or (stop is not None and stop.requested):
                log.warning("no supervisor config token after %.0f s: fingerprint not checked", timeout_s)
                ann.checked = True
                return False
            time.sleep(0.01)
        if ann.fingerprint in ref:
            ann.checked = True
            log.info("config fingerprint %s matches the supervisor's", ann.fingerprint)
            return True
        ref_fp = sorted(ref)[0]
        ref_flat = _await_digest(digests, REFERENCE, ref_fp, DIGEST_WAIT_S)
        msg = mismatch_message(ann.name, ann.fingerprint, ref_fp, ann.flat, ref_flat)
        log.error("refused: %s; not ready, the run does not start", msg)
        end = time.monotonic() + LINGER_S
        while time.monotonic() < end:  # the sim names the keys from this digest
            ann.put_digest()
            time.sleep(0.25)
        raise ConfigRefused(msg)
    finally:
        digests.close()
        live.close()


class SimGate:
    """The sim's start condition on the config tokens (see the module docstring)."""

    def __init__(self, bus: Bus, cfg: RunConfig, ann: Announcement) -> None:
        self.ann, self.n_uav = ann, cfg.n_uav
        self._digests = bus.subscribe(
            keys.all_configs(cfg.swarm), ConfigDigest, capacity=64, check=src_matches
        )
        self._seen: dict[tuple[str, str], dict | None] = {}

    def missing(self, alive: set[str]) -> list[str]:
        """Names whose config token is not there yet (``supervisor``, ``uav<i>``)."""
        have = tokens_by_name(alive)
        want = [REFERENCE, *(f"uav{i}" for i in range(self.n_uav))]
        return [n for n in want if n not in have]

    def check(self, alive: set[str]) -> None:
        """Raises :class:`ConfigRefused` if the sim's or any agent's fingerprint differs from the supervisor's
        (naming the keys from the digests); returns otherwise (also while tokens are still missing)."""
        have = tokens_by_name(alive)
        have.setdefault(self.ann.name, set()).add(self.ann.fingerprint)  # whether or not it sees its own
        ref = have.get(REFERENCE)
        if not ref:
            return
        ref_fp = sorted(ref)[0]
        for name, fps in sorted(have.items()):
            if name == REFERENCE or fps <= {ref_fp}:
                continue
            fp = sorted(fps - {ref_fp})[0]
            ref_flat = _await_digest(self._digests, REFERENCE, ref_fp, DIGEST_WAIT_S, self._seen)
            mine = (self.ann.flat if name == self.ann.name
                    else _await_digest(self._digests, name, fp, DIGEST_WAIT_S, self._seen))  # fmt: skip
            raise ConfigRefused(mismatch_message(name, fp, ref_fp, mine, ref_flat))

    def close(self) -> None:
        self._digests.close()
