"""Where the live samples come from: a replayed file, UDP frames, MQTT frames.

``--source`` takes one of (:func:`parse_source`):

* ``replay:FILE`` — any file the readers take (:func:`cutforce.io.open_trace` with the machine
  file's ``[signals]``), paced in real time, ``rate`` times faster (or slower); a gap in the
  file breaks the stream's continuity there;
* ``udp://HOST:PORT`` — frames of :mod:`cutforce.live.frames`, one per datagram, received on
  that address (``0.0.0.0`` for every interface);
* ``mqtt://HOST:PORT/TOPIC`` — the same frames as the messages of ``TOPIC`` on an MQTT broker
  (:mod:`cutforce.live.mqtt`); the events are published to ``TOPIC/events``.

Every source is an asynchronous iterator of :class:`~cutforce.live.frames.Block` (``async
for block in source.blocks()``) with ``counters`` (:class:`StreamCounters`), ``ended`` and
``close()``. A replay ends; UDP and MQTT sources wait for their sender, which may stop and
come back (a break of continuity, marked) without the command restarting.
"""

from __future__ import annotations

import asyncio
import math
import re
import socket
import time
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cutforce.io import open_trace
from cutforce.io.mapping import SignalMapping
from cutforce.live.frames import Block, FrameJoiner, StreamCounters
from cutforce.trace import Trace

__all__ = [
    "BLOCK_DURATION",
    "SOCKET_BUFFER",
    "ReplaySource",
    "SourceSpec",
    "UdpSource",
    "parse_source",
]

BLOCK_DURATION = 0.01
"""[s] A replay hands on its samples in blocks of this length (as a 10 ms PLC task would)."""
SOCKET_BUFFER = 8 << 20
"""[bytes] Receive buffer asked for the UDP socket (0.7 s of frames at 20 kHz)."""
_READ_CHUNK = 1 << 15


@dataclass(frozen=True)
class SourceSpec:
    """A parsed ``--source``.

    Parameters
    ----------
    kind : {"replay", "udp", "mqtt"}
    path : Path or None
        The replayed file.
    host : str
    port : int
    topic : str
        MQTT topic of the frames.
    """

    kind: str
    path: Path | None = None
    host: str = ""
    port: int = 0
    topic: str = ""

    def __str__(self) -> str:
        if self.kind == "replay":
            return f"replay:{self.path}"
        if self.kind == "udp":
            return f"udp://{self.host}:{self.port}"
        return f"mqtt://{self.host}:{self.port}/{self.topic}"


_NET = re.compile(r"^(udp|mqtt)://(\[[^\]]+\]|[^:/]+):(\d+)(?:/(.*))?$")


def parse_source(text: str) -> SourceSpec:
    """Parse ``replay:FILE``, ``udp://HOST:PORT`` or ``mqtt://HOST:PORT/TOPIC``.

    Parameters
    ----------
    text : str

    Returns
    -------
    SourceSpec

    Raises
    ------
    ValueError
        Saying which forms are understood.
    """
    forms = "replay:FILE, udp://HOST:PORT or mqtt://HOST:PORT/TOPIC"
    if text.startswith("replay:"):
        path = text[len("replay:"):]
        if not path:
            raise ValueError(f"source {text!r}: no file after 'replay:'")
        return SourceSpec("replay", path=Path(path))
    m = _NET.match(text)
    if not m:
        raise ValueError(f"source {text!r}: expected {forms}")
    kind, host, port, topic = m[1], m[2].strip("[]"), int(m[3]), m[4]
    if not 0 < port < 65536:
        raise ValueError(f"source {text!r}: port {port} is not in 1..65535")
    if kind == "udp":
        if topic:
            raise ValueError(f"source {text!r}: a UDP source has no path; expected {forms}")
        return SourceSpec("udp", host=host, port=port)
    if not topic or any(c in topic for c in "#+"):
        raise ValueError(f"source {text!r}: give the frames' MQTT topic (no wildcards)"
                         " after the port")
    return SourceSpec("mqtt", host=host, port=port, topic=topic)


def _split_at_gaps(trace: Trace) -> Iterator[tuple[Trace, bool]]:
    """Split a chunk where its time jumps by more than 1.5 sample periods."""
    jumps = np.flatnonzero(np.diff(trace.time) > 1.5 * trace.sample_period) + 1
    start = 0
    for stop in [*jumps.tolist(), len(trace)]:
        yield trace.slice(start, stop), start > 0
        start = stop


class ReplaySource:
    """A file replayed in real time (see the module docstring).

    Parameters
    ----------
    path : Path
        Any file the readers take.
    mapping : SignalMapping
        The machine file's ``[signals]``.
    rate : float
        Replay speed: 2 replays twice as fast as recorded.
    block_duration : float
        [s] of samples per block.
    clock : callable
        Wall clock [s since the epoch].
    """

    def __init__(self, path: Path, mapping: SignalMapping, rate: float = 1.0,
                 block_duration: float = BLOCK_DURATION, clock=time.time) -> None:
        if not (rate > 0 and math.isfinite(rate)):
            raise ValueError(f"replay rate must be positive, got {rate!r}")
        self.path = Path(path)
        self.description = f"replay:{self.path}" + (f" at {rate:g}×" if rate != 1 else "")
        self.rate = float(rate)
        self.block_duration = float(block_duration)
        self.counters = StreamCounters()
        self.ended = False
        self._clock = clock
        # opened now, so that a missing column or file fails before anything is served
        self._stream = open_trace(self.path, mapping, chunk_size=_READ_CHUNK, allow_gaps=True)

    async def blocks(self) -> AsyncIterator[Block]:
        """Yield the file's samples in blocks, each when it is due."""
        chunks = iter(self._stream)
        pending = asyncio.ensure_future(asyncio.to_thread(next, chunks, None))
        t0 = wall0 = math.nan
        first = True
        while True:
            chunk = await pending
            if chunk is None:
                break
            pending = asyncio.ensure_future(asyncio.to_thread(next, chunks, None))
            for piece, gap in _split_at_gaps(chunk):
                step = max(1, round(self.block_duration / piece.sample_period))
                for start in range(0, len(piece), step):
                    block = piece.slice(start, min(start + step, len(piece)))
                    if math.isnan(t0):
                        t0, wall0 = float(block.time[0]), self._clock()
                    due = wall0 + (float(block.time[-1]) - t0) / self.rate
                    wait = due - self._clock()
                    if wait > 0:
                        await asyncio.sleep(wait)
                    restart = first or (gap and start == 0)
                    self.counters.frames += 1
                    self.counters.samples += len(block)
                    if restart and not first:
                        self.counters.restarts += 1
                    yield Block(block, due, restart=restart,
                                reason="start" if first else "gap in the file" if restart else "")
                    first = False
        self.ended = True

    def close(self) -> None:
        """Nothing to release (the reader closes with its iterator)."""


class _Datagrams(asyncio.DatagramProtocol):
    def __init__(self, source: UdpSource) -> None:
        self.source = source

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        self.source.receive(data, time.time())


class UdpSource:
    """Frames received as UDP datagrams (see the module docstring).

    Parameters
    ----------
    host : str
        Address to listen on.
    port : int
    mapping : SignalMapping
        The machine file's ``[signals]`` (scales, sample period).
    """

    def __init__(self, host: str, port: int, mapping: SignalMapping) -> None:
        self.description = f"udp://{host}:{port}"
        self.host, self.port = host, int(port)
        self.joiner = FrameJoiner(mapping, source=self.description)
        self.counters = self.joiner.counters
        self.ended = False
        self.queue: asyncio.Queue[Block] = asyncio.Queue()
        self._transport: asyncio.DatagramTransport | None = None
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, SOCKET_BUFFER)
        self._sock.bind((host, self.port))  # now: a busy port fails before anything is served
        self.port = self._sock.getsockname()[1]

    @property
    def backlog(self) -> int:
        """Blocks received and not yet taken."""
        return self.queue.qsize()

    def receive(self, payload: bytes, entered: float) -> None:
        """Take one datagram (called on the event loop)."""
        block = self.joiner.push(payload, entered)
        if block is not None:
            self.queue.put_nowait(block)

    async def blocks(self) -> AsyncIterator[Block]:
        """Yield the blocks as frames arrive (never ends by itself)."""
        loop = asyncio.get_running_loop()
        self._transport, _ = await loop.create_datagram_endpoint(
            lambda: _Datagrams(self), sock=self._sock)
        while True:
            yield await self.queue.get()

    def close(self) -> None:
        """Close the socket."""
        if self._transport is not None:
            self._transport.close()
        else:
            self._sock.close()
