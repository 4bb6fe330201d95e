"""Live view: the channels of ``run.mcap`` served while the run goes over the Foxglove WebSocket protocol
(``foxglove-sdk``'s server; Foxglove's "Open connection" at ``ws://127.0.0.1:PORT`` shows them).

Why foxglove-sdk and not rerun-sdk: the recording is MCAP with the Foxglove schemas, and the Foxglove
WebSocket protocol carries exactly those channels (same topics, schemas, encodings), so the live view and
the file are one set of messages produced once by :class:`swarmrt.run.mcaplog.McapLog`; rerun has its own
data model, its own viewer and would need a second encoding of everything.

:class:`LiveView` is fed by ``McapLog`` (``put``: topic, schema name, JSON or msgpack bytes, sim time ns).
Channels are advertised when they first carry a message; a client that connects late gets every channel
advertised so far, a client that goes away costs nothing (the server drops its queue). Messages go out
through the server's per-client queues on its own threads: ``put`` does not wait for a client. Binds to
``127.0.0.1`` unless told otherwise (``supervisor.live_host``). A replay (:mod:`swarmrt.run.replay`)
advertises every channel first (:meth:`LiveView.declare`) and waits for a client's first subscription
(:meth:`LiveView.wait_subscribed`) so that the viewer sees the run from its start.
"""

from __future__ import annotations

import json
import logging
import threading

from swarmrt.run.mcaplog import SCHEMAS

log = logging.getLogger(__name__)


class LiveView:
    """A Foxglove WebSocket server on ``host``:``port`` (0: a free port; the bound one is ``self.port``)."""

    def __init__(self, host: str = "127.0.0.1", port: int = 8765, name: str = "swarmrt") -> None:
        import foxglove  # only a run with a live view loads the SDK

        self._fg = foxglove
        self.ctx = foxglove.Context()  # its own context: nothing else of the process logs to it
        self.subscribed = threading.Event()  # set on any client's first subscription (server thread)
        listener = _listener(foxglove, self.subscribed)
        self.server = foxglove.start_server(
            name=name, host=host, port=port, context=self.ctx, server_listener=listener
        )
        self.host, self.port = host, int(self.server.port)
        self._chans: dict[str, object] = {}
        self._schemas = {
            n: foxglove.Schema(name=n, encoding="jsonschema", data=json.dumps(s).encode())
            for n, s in SCHEMAS.items()
        }
        log.info("live view on ws://%s:%d (Foxglove WebSocket protocol)", host, self.port)

    def put(self, topic: str, schema: str | None, data: bytes, log_time_ns: int) -> None:
        """One message of ``topic``: JSON with the named schema, or (``schema`` None) a msgpack wire message."""
        self.declare(topic, schema).log(data, log_time=log_time_ns)

    def declare(self, topic: str, schema: str | None):
        """The channel of ``topic`` (advertised to the clients when made); ``schema`` as in :meth:`put`."""
        ch = self._chans.get(topic)
        if ch is None:
            if schema is None:
                ch = self._fg.Channel(topic, message_encoding="msgpack", schema=self._fg.Schema(
                    name="swarmrt.msgpack", encoding="", data=b""), context=self.ctx)  # fmt: skip
            else:
                ch = self._fg.Channel(
                    topic, message_encoding="json", schema=self._schemas[schema], context=self.ctx
                )
            self._chans[topic] = ch
        return ch

    def wait_subscribed(self, timeout: float | None) -> bool:
        """Wait up to ``timeout`` s (None: for ever) for a client to subscribe to a channel."""
        return self.subscribed.wait(timeout)

    def close(self) -> None:
        """Stop the server (idempotent)."""
        if self.server is not None:
            self.server.stop()
            self.server = None


def _listener(foxglove, subscribed: threading.Event):
    """A ``foxglove.ServerListener`` that only notes (in ``subscribed``) that a client subscribed."""

    class Listener(foxglove.ServerListener):
        def on_subscribe(self, client, channel) -> None:
            subscribed.set()

    return Listener()
