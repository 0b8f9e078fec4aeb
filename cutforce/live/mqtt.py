"""The shop's message bus: frames in from an MQTT topic, events out to ``TOPIC/events``.

One client per run (paho-mqtt, its network loop in its own thread; it reconnects by
itself, every 1–2 s, when the broker goes away and comes back):

* ``TOPIC`` — subscribed: each message is one frame (:mod:`cutforce.live.frames`), joined
  like UDP datagrams;
* ``TOPIC/events`` — each monitor event as one JSON object (QoS 1: delivered at least once;
  queued while the broker is away and sent when it is back);
* ``TOPIC/status`` — ``online`` while the command runs, ``offline`` when it ends or dies (the
  broker's will), retained, so that a PLC or a dashboard sees whether monitoring is on.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import time
from collections.abc import AsyncIterator
from typing import Any

import paho.mqtt.client as paho

from cutforce.io.mapping import SignalMapping
from cutforce.live.frames import Block, FrameJoiner

__all__ = ["EVENTS_SUFFIX", "STATUS_SUFFIX", "MqttLink", "MqttSource"]

EVENTS_SUFFIX = "/events"
STATUS_SUFFIX = "/status"


class MqttLink:
    """One MQTT client: publishes events and status, optionally receives frames.

    Parameters
    ----------
    host : str
    port : int
    topic : str
        Base topic (frames, when subscribed; ``/events``, ``/status`` below it).
    client_id : str
        MQTT client id ("" lets the broker choose).
    """

    def __init__(self, host: str, port: int, topic: str, client_id: str = "") -> None:
        self.host, self.port, self.topic = host, int(port), topic
        self.events_topic = topic + EVENTS_SUFFIX
        self.status_topic = topic + STATUS_SUFFIX
        self.connected = False
        self.connects = 0
        self.published = 0
        self._on_frame: Any = None
        client = paho.Client(paho.CallbackAPIVersion.VERSION2, client_id=client_id)
        client.will_set(self.status_topic, "offline", qos=1, retain=True)
        client.reconnect_delay_set(min_delay=1, max_delay=2)
        client.on_connect = self._connected
        client.on_disconnect = self._disconnected
        client.on_message = self._message
        self.client = client

    def start(self) -> None:
        """Connect in the background (retried until the broker answers)."""
        self.client.connect_async(self.host, self.port, keepalive=10)
        self.client.loop_start()

    def subscribe_frames(self, callback: Any) -> None:
        """Call ``callback(payload, entered)`` for each message of ``topic`` (network thread)."""
        self._on_frame = callback

    def _connected(self, client: paho.Client, userdata: Any, flags: Any, reason: Any,
                   properties: Any) -> None:  # fmt: skip
        if reason.is_failure:
            return
        self.connected = True
        self.connects += 1
        client.publish(self.status_topic, "online", qos=1, retain=True)
        if self._on_frame is not None:
            client.subscribe(self.topic, qos=0)

    def _disconnected(self, client: paho.Client, userdata: Any, flags: Any, reason: Any,
                      properties: Any) -> None:  # fmt: skip
        self.connected = False

    def _message(self, client: paho.Client, userdata: Any, message: paho.MQTTMessage) -> None:
        if self._on_frame is not None and message.topic == self.topic:
            self._on_frame(message.payload, time.time())

    def emit(self, event: dict[str, Any]) -> None:
        """Publish one event to ``TOPIC/events`` (QoS 1; queued while disconnected)."""
        self.client.publish(self.events_topic, json.dumps(event, allow_nan=False), qos=1)
        self.published += 1

    def health(self) -> dict[str, Any]:
        """Return the connection state for the page."""
        return {"broker": f"{self.host}:{self.port}", "connected": self.connected,
                "connects": self.connects, "published": self.published}  # fmt: skip

    def close(self) -> None:
        """Say ``offline``, disconnect and stop the network thread."""
        if self.connected:
            info = self.client.publish(self.status_topic, "offline", qos=1, retain=True)
            with contextlib.suppress(RuntimeError):
                info.wait_for_publish(timeout=2.0)
        self.client.disconnect()
        self.client.loop_stop()


class MqttSource:
    """Frames received as the messages of an MQTT topic (see the module docstring).

    Parameters
    ----------
    link : MqttLink
        The run's client (it also publishes the events).
    mapping : SignalMapping
        The machine file's ``[signals]``.
    """

    def __init__(self, link: MqttLink, mapping: SignalMapping) -> None:
        self.link = link
        self.description = f"mqtt://{link.host}:{link.port}/{link.topic}"
        self.joiner = FrameJoiner(mapping, source=self.description)
        self.counters = self.joiner.counters
        self.ended = False
        self.queue: asyncio.Queue[Block] = asyncio.Queue()
        """Blocks received and not yet taken."""
        self._loop: asyncio.AbstractEventLoop | None = None

    @property
    def backlog(self) -> int:
        """Blocks received and not yet taken."""
        return self.queue.qsize()

    def _receive(self, payload: bytes, entered: float) -> None:
        block = self.joiner.push(payload, entered)
        if block is not None:
            self.queue.put_nowait(block)

    def _from_network(self, payload: bytes, entered: float) -> None:
        assert self._loop is not None
        self._loop.call_soon_threadsafe(self._receive, payload, entered)

    async def blocks(self) -> AsyncIterator[Block]:
        """Connect, then yield the blocks as frames arrive (never ends by itself)."""
        self._loop = asyncio.get_running_loop()
        self.link.subscribe_frames(self._from_network)
        self.link.start()
        while True:
            yield await self.queue.get()

    def close(self) -> None:
        """Leave the link open: its owner (the runner) closes it."""
