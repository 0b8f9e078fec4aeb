"""The page and its data: a Starlette app, one binary WebSocket per browser.

Routes: ``/`` the page, ``/static/...`` its script and style (shipped in the package),
``/api/status`` the run's configuration and health as JSON, ``/api/events`` the alarm list,
``/ws`` the live data.

The WebSocket protocol (docs/live.md has it in full). The browser sends JSON text:
``{"type": "view", "window": s, "width": px, "smooth": bool}`` (what to plot:
window, plot width, display low-pass or not), ``{"type": "ping", "t": ms}``
(clock sync, answered by a ``pong`` with the server's clock), ``{"type": "ack", "seq": n,
...}`` after drawing update ``n`` (with the latencies it measured) and ``{"type":
"acknowledge"}`` (the operator acknowledges the alarms). The server sends JSON text
(``hello`` with the configuration and every event so far, ``event``, ``alarms`` after an
acknowledgement, ``pong``) and binary updates: a little-endian uint32 ``L``, ``L`` bytes of
JSON header, zero padding to a multiple of 4, then the float32 arrays the header lists
(``arrays``: name and length, in order): the envelope's ``min``, ``max`` and ``valid``
columns, the ``spectrum`` and the per-tooth ``teeth`` peaks. The header carries the time
stamps the page measures its latency with (``entered``: wall clock at which the newest
sample entered), the markers of breaks and events in the window, and the stream's health.

Flow control: at most :data:`IN_FLIGHT` updates are unacknowledged per browser and at most
:data:`UPDATE_RATE` are sent per second, so a slow browser gets fewer updates, never a queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import FileResponse, JSONResponse
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from cutforce.live.pipeline import LivePipeline
from cutforce.live.view import Spectrum

__all__ = ["IN_FLIGHT", "STATIC", "UPDATE_RATE", "LiveHub", "create_app", "encode_update"]

STATIC = Path(__file__).parent / "static"
"""The page's files."""
UPDATE_RATE = 30.0
"""Most updates per second per browser."""
IN_FLIGHT = 2
"""Most unacknowledged updates per browser."""
_SPECTRUM_INTERVAL = 0.1  # s between spectrum computations (shared by all browsers)


def encode_update(header: dict[str, Any], arrays: list[tuple[str, np.ndarray]]) -> bytes:
    """Pack a binary update: uint32 header length, JSON header, padding, float32 arrays.

    Parameters
    ----------
    header : dict
        JSON values; ``arrays`` (names and lengths) is added.
    arrays : list of (str, ndarray)
        Sent as little-endian float32, in order.

    Returns
    -------
    bytes
    """
    header = {**header, "arrays": [[name, int(a.shape[0])] for name, a in arrays]}
    text = json.dumps(header, allow_nan=False, separators=(",", ":")).encode("utf-8")
    pad = (-(4 + len(text))) % 4
    body = b"".join(np.ascontiguousarray(a, dtype="<f4").tobytes() for _, a in arrays)
    return struct.pack("<I", len(text)) + text + b" " * pad + body


@dataclass(eq=False)  # one per connection, hashed by identity
class _Client:
    websocket: WebSocket
    window: float = 2.0
    width: int = 1000
    smooth: bool = True
    in_flight: int = 0
    seq: int = 0
    last_sent: float = 0.0
    sent_samples: int = -1
    outbox: asyncio.Queue[str] = field(default_factory=asyncio.Queue)
    report: dict[str, Any] = field(default_factory=dict)  # what the page measured
    lock: asyncio.Lock = field(default_factory=asyncio.Lock)  # one send at a time
    connected: float = field(default_factory=time.time)


class LiveHub:
    """What the web side serves: the pipeline, the source's and the bus's health.

    Parameters
    ----------
    pipeline : LivePipeline
    config : dict
        Shown on the page (machine, method, source, spindle speed, flutes, ...).
    health : callable
        Returns the source's (and the bus's) health as a dictionary.
    """

    def __init__(self, pipeline: LivePipeline, config: dict[str, Any],
                 health: Callable[[], dict[str, Any]]) -> None:
        self.pipeline = pipeline
        self.config = config
        self._health = health
        self.clients: set[_Client] = set()
        self.closing = False
        self._spectrum: Spectrum | None = None
        self._spectrum_at = -math.inf
        self._spectrum_samples = -1
        self.reports: list[dict[str, Any]] = []  # last report of each browser gone
        pipeline.alarms.listeners.append(self._on_alarm)

    def _on_alarm(self, entry: dict[str, Any] | None) -> None:
        if entry is not None:
            entry["display_time"] = self._display_time(entry.get("time"))
        text = json.dumps({"type": "event", "event": _clean(entry)} if entry is not None
                          else {"type": "alarms", "events": _clean(self.pipeline.alarms.events)})
        for c in self.clients:
            c.outbox.put_nowait(text)

    def _display_time(self, t: Any) -> float | None:
        view = self.pipeline.view
        if t is None or view is None:
            return None
        return float(view.display_time(float(t)))

    def status(self) -> dict[str, Any]:
        """Return the configuration and health as JSON values (``/api/status``)."""
        return _clean({
            "config": self.config,
            "health": self.health(),
            "states": self.pipeline.alarms.states(),
            "clients": [c.report for c in self.clients],
            "events": len(self.pipeline.alarms.events),
        })

    def health(self) -> dict[str, Any]:
        """Source, bus and pipeline health."""
        return {**self.pipeline.health(), **self._health(), "browsers": len(self.clients)}

    def spectrum(self) -> Spectrum | None:
        """Return the latest spectrum, recomputed at most every 0.1 s when there are new samples."""
        view = self.pipeline.view
        if view is None:
            return None
        now = time.monotonic()
        samples = self.pipeline.counters.samples
        if samples != self._spectrum_samples and now - self._spectrum_at >= _SPECTRUM_INTERVAL:
            self._spectrum = view.spectrum()
            self._spectrum_at, self._spectrum_samples = now, samples
        return self._spectrum

    def update(self, client: _Client) -> bytes | None:
        """Build the next binary update for one browser (None before any sample)."""
        p = self.pipeline
        view = p.view
        if view is None:
            return None
        env = view.envelope(client.window, client.width, client.smooth)
        spec = self.spectrum()
        teeth = view.tooth_peaks()
        client.seq += 1
        breaks = [[t, r] for t, r in p.breaks_shown if t >= env.start]
        markers = [[e["display_time"], e.get("kind"), e.get("severity"), e["id"]]
                   for e in p.alarms.events[-200:]
                   if e.get("display_time") is not None and e["display_time"] >= env.start]
        header = {
            "type": "update", "seq": client.seq, "start": env.start, "end": env.end,
            "smooth": client.smooth, "cutoff": view.cutoff,
            "newest": view.newest, "newest_time": p.newest_time,
            "entered": p.entered, "sent": time.time(),
            "breaks": breaks, "markers": markers,
            "spectrum": None if spec is None else {
                "step": spec.frequency_step, "harmonics": spec.harmonics.tolist(),
                "spindle": spec.spindle, "samples": spec.samples},
            "teeth": {"flute": teeth.flute.tolist(), "flutes": view.flutes},
            "states": p.alarms.states(), "health": self.health(),
        }  # fmt: skip
        arrays = [("min", env.minimum), ("max", env.maximum), ("valid", env.valid),
                  ("spectrum", np.zeros(0) if spec is None else spec.amplitude),
                  ("teeth", teeth.peak)]  # fmt: skip
        return encode_update(_clean(header), arrays)

    def hello(self) -> str:
        """Return the first message to a browser: configuration and every event so far."""
        return json.dumps(_clean({"type": "hello", "config": self.config,
                                  "events": self.pipeline.alarms.events,
                                  "server": time.time()}))  # fmt: skip

    async def serve_client(self, websocket: WebSocket) -> None:
        """Talk to one browser until it goes (or the hub closes)."""
        await websocket.accept()
        client = _Client(websocket)
        self.clients.add(client)
        receiver = asyncio.create_task(self._receive(client))
        try:
            async with client.lock:
                await websocket.send_text(self.hello())
            while not self.closing and not receiver.done():
                while not client.outbox.empty():
                    async with client.lock:
                        await websocket.send_text(client.outbox.get_nowait())
                now = time.monotonic()
                samples = self.pipeline.counters.samples
                fresh = samples != client.sent_samples or now - client.last_sent > 1.0
                if client.in_flight < IN_FLIGHT and fresh \
                        and now - client.last_sent >= 1.0 / UPDATE_RATE:
                    data = self.update(client)
                    if data is not None:
                        client.in_flight += 1
                        client.last_sent, client.sent_samples = now, samples
                        async with client.lock:
                            await websocket.send_bytes(data)
                due = client.last_sent + 1.0 / UPDATE_RATE - time.monotonic()
                await asyncio.sleep(min(max(due, 0.002), 0.02))
        except (WebSocketDisconnect, RuntimeError, OSError):
            pass
        finally:
            self.clients.discard(client)
            if client.report:
                self.reports = [*self.reports[-15:], client.report]
            receiver.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await receiver
            if self.closing:
                with contextlib.suppress(Exception):
                    await websocket.close(1001)

    async def _receive(self, client: _Client) -> None:
        while True:
            text = await client.websocket.receive_text()
            try:
                message = json.loads(text)
                kind = message.get("type")
            except (ValueError, AttributeError):
                continue
            if kind == "view":
                client.window = float(message.get("window", client.window))
                client.width = int(message.get("width", client.width))
                client.smooth = bool(message.get("smooth", client.smooth))
                client.sent_samples = -1
            elif kind == "ack":
                client.in_flight = max(0, client.in_flight - 1)
                report = message.get("report")
                if isinstance(report, dict):
                    client.report = report
            elif kind == "ping":  # answered at once: the page's clock sync needs a short path
                async with client.lock:
                    await client.websocket.send_text(json.dumps(
                        {"type": "pong", "t": message.get("t"), "server": time.time()}))
            elif kind == "acknowledge":
                self.pipeline.alarms.acknowledge()


def create_app(hub: LiveHub) -> Starlette:
    """Return the Starlette app of the page (see the module docstring)."""

    async def index(request: Request) -> FileResponse:
        return FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-cache"})

    async def status(request: Request) -> JSONResponse:
        return JSONResponse(hub.status())

    async def events(request: Request) -> JSONResponse:
        return JSONResponse(_clean(hub.pipeline.alarms.events))

    return Starlette(routes=[
        Route("/", index),
        Route("/api/status", status),
        Route("/api/events", events),
        WebSocketRoute("/ws", hub.serve_client),
        Mount("/static", StaticFiles(directory=STATIC), name="static"),
    ])  # fmt: skip


def _clean(value: Any) -> Any:
    """JSON values: NaN and inf become None, numpy scalars plain numbers."""
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
