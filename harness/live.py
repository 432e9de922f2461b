"""A live view of a run: a foxglove-sdk WebSocket server on 127.0.0.1 that streams the
recording's channels as the run writes them (`Recorder(live=...)`), stamped with the
run's simulated time, which it also broadcasts as the server's time.

A viewer must never slow the run down by more than a few per cent, so the view is
throttled two ways: each topic is sent at most `max_rate` Hz of simulated time (the
event log and the scene whenever they change), and once the time spent on the view
exceeds `budget` of the run's wall time so far, messages are dropped until it is back
under (`dropped` counts them). That time is the wall time the run's thread spends here.
foxglove-sdk's server serialises and sends on threads of its own, outside the GIL; their
CPU is not counted, because the process's other threads also include OpenCV's and
torch's workers, and counting those dropped every message of a camera run on an idle
machine. A viewer's own CPU on the same machine is beyond its reach too. A channel nobody subscribes to costs a lookup. A viewer who
subscribes late still gets the latest message of each latched topic (the scene, the
last event) with the next message the run sends.

Clients may publish JSON (`ClientPublish`): `on_client_topic` routes each topic's messages
to a handler (`harness.foxglove_hand`, a person's hand from Foxglove's Teleop panel).
"""
from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager

import foxglove
from foxglove.websocket import Capability, ChannelView, Client, ClientChannel, ServerListener

from harness.channel_schemas import json_schema
from harness.cli_defaults import DEFAULT_PORT
from harness.exit_status import BadInput
from harness.recording import FoxgloveMessage, protobuf_schema

LATCHED = frozenset({"/scene", "/log", "/events"})  # sent whole, and again to a new subscriber


class LiveView(ServerListener):
    """The WebSocket server and one foxglove-sdk channel per recorded topic."""

    def __init__(self, port: int = DEFAULT_PORT, max_rate: float = 20.0, budget: float | None = 0.05) -> None:
        """`budget` None: no time budget, only the rate (a dry run's pacing is wall time, and
        its other threads are the masters' streams)."""
        self.context = foxglove.Context()
        self.server = foxglove.start_server(name="ciac-harness", host="127.0.0.1", port=port, context=self.context,
                                            capabilities=[Capability.Time, Capability.ClientPublish],
                                            supported_encodings=["json"], server_listener=self)
        self._client_topics: dict[tuple[int, int], str] = {}  # (client, client channel): topic
        self._handlers: dict[str, Callable[[dict], None]] = {}
        self.port = self.server.port
        self._min_interval_ns = round(1e9 / max_rate)
        self._budget = budget
        self._channels: dict[str, foxglove.Channel] = {}
        self._sent: dict[str, int] = {}  # topic: log time of the last message sent
        self._latest: dict[str, tuple[int, bytes]] = {}  # latched topic: its last message
        self._resend: set[str] = set()  # latched topics newly subscribed
        self._started = time.perf_counter()
        self._spent = 0.0
        self._time_sent = -1
        self.sent = self.dropped = 0

    @property
    def url(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def on_client_topic(self, topic: str, handler: Callable[[dict], None]) -> None:
        """Call `handler(message)` with every JSON message a client publishes on `topic`
        (on the server's thread)."""
        self._handlers[topic] = handler

    # ServerListener: called on the server's thread
    def on_subscribe(self, client: Client, channel: ChannelView) -> None:
        if channel.topic in LATCHED:
            self._resend.add(channel.topic)

    def on_client_advertise(self, client: Client, channel: ClientChannel) -> None:
        self._client_topics[(client.id, channel.id)] = channel.topic

    def on_client_unadvertise(self, client: Client, client_channel_id: int) -> None:
        self._client_topics.pop((client.id, client_channel_id), None)

    def on_message_data(self, client: Client, client_channel_id: int, data: bytes) -> None:
        handler = self._handlers.get(self._client_topics.get((client.id, client_channel_id), ""))
        if handler is not None:
            try:
                message = json.loads(data)
            except ValueError:
                return  # not JSON: nothing a hand can follow
            if isinstance(message, dict):
                handler(message)

    def publish(self, topic: str, t: float, payload: dict) -> None:
        """A JSON message under the topic's named schema, at `t` s (throttled as `offer`)."""
        self.offer(topic, round(t * 1e9), json_schema(topic), "json", json.dumps(payload).encode())

    def publish_foxglove(self, topic: str, t: float, message: FoxgloveMessage) -> None:
        """A Foxglove well-known message at `t` s (throttled as `offer`)."""
        self.offer(topic, round(t * 1e9), protobuf_schema(message), "protobuf", message.encode())

    def offer(self, topic: str, log_time_ns: int, schema: tuple[str, str, bytes], encoding: str, data: bytes) -> None:
        """One recorded message: sent now, or dropped by the throttle (see the module doc)."""
        start = time.perf_counter()
        latched = topic in LATCHED
        if latched:
            self._latest[topic] = (log_time_ns, data)
        elif self._budget is not None and self._spent > self._budget * (start - self._started):
            self.dropped += 1
            return
        channel = self._channels.get(topic)
        if channel is None:
            name, schema_encoding, schema_data = schema
            channel = self._channels[topic] = foxglove.Channel(
                topic, schema=foxglove.Schema(name=name, encoding=schema_encoding, data=schema_data),
                message_encoding=encoding, context=self.context)
        if latched:
            self._resend.discard(topic)  # this message is its newest
        if latched or log_time_ns - self._sent.get(topic, -self._min_interval_ns) >= self._min_interval_ns:
            if channel.has_sinks():
                channel.log(data, log_time=log_time_ns)
                self.sent += 1
            self._sent[topic] = log_time_ns
        if self._resend:
            self._send_latched()
        if log_time_ns - self._time_sent >= self._min_interval_ns:
            self.server.broadcast_time(log_time_ns)
            self._time_sent = log_time_ns
        self._spent += time.perf_counter() - start

    def _send_latched(self) -> None:
        while self._resend:
            topic = self._resend.pop()
            if topic in self._latest and topic in self._channels:
                log_time, data = self._latest[topic]
                self._channels[topic].log(data, log_time=log_time)

    @property
    def overhead(self) -> float:
        """The fraction of the run's wall time spent on the view so far (see the module doc)."""
        return self._spent / max(time.perf_counter() - self._started, 1e-9)

    def close(self) -> None:
        self.server.stop()


@contextmanager
def live_view(port: int | None, budget: float | None = 0.05) -> Iterator[LiveView | None]:
    """A `LiveView` on `port` for the block (None: no view), its address printed first."""
    if port is None:
        yield None
        return
    if not 0 <= port <= 65535:
        raise BadInput(f"--live: expected a port in 0..65535, got {port}")
    try:
        view = LiveView(port, budget=budget)
    except RuntimeError as error:
        raise BadInput(f"--live: cannot listen on 127.0.0.1:{port}: {error}") from None
    print(f"live view: {view.url} (Foxglove: open a connection, Foxglove WebSocket)", flush=True)
    try:
        yield view
    finally:
        print(f"live view: {view.sent} messages sent, {view.dropped} dropped by the throttle, "
              f"{100 * view.overhead:.1f} % of the run's wall time", file=sys.stderr, flush=True)
        view.close()
