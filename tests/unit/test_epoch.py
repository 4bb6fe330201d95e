"""The header's sender epoch: strictly validated, on the wire, optional for older senders."""

import msgpack
import pytest
from pydantic import ValidationError

from bus_schemas import EPOCH_MAX, Header, PlanBroadcast, Sequencer, new_epoch, pack, unpack


def test_epoch_is_strict_and_bounded():
    assert Header(src="a", seq=0, stamp=0.0).epoch == 0  # not given: 0
    assert Header(src="a", seq=0, stamp=0.0, epoch=EPOCH_MAX).epoch == EPOCH_MAX
    for bad in (-1, EPOCH_MAX + 1, 1.0, True, "5"):
        with pytest.raises(ValidationError):
            Header(src="a", seq=0, stamp=0.0, epoch=bad)
    epochs = {new_epoch() for _ in range(100)}
    assert len(epochs) == 100 and all(1 <= e <= EPOCH_MAX for e in epochs)


def test_epoch_travels_and_older_payloads_decode_with_epoch_zero():
    hdr = Sequencer("uav1", epoch=0xABCDEF).next(stamp=0.5)
    plan = PlanBroadcast(header=hdr, uav=1, t0=0.5, dt=0.05, pos=[(0.0, 0.0, 1.0)], vel=[(0.0, 0.0, 0.0)])
    raw = pack(plan)
    assert msgpack.unpackb(raw)["header"]["epoch"] == 0xABCDEF
    assert unpack(raw, PlanBroadcast).header.epoch == 0xABCDEF
    old = msgpack.unpackb(raw)
    del old["header"]["epoch"]  # a sender from before epochs
    assert unpack(msgpack.packb(old), PlanBroadcast).header.epoch == 0
