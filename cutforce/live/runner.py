"""One process: source → estimator → monitors → page, event file, archive, MQTT.

:class:`LiveRun` builds everything from a :class:`LiveSettings` (so that a missing file, a
busy port or an unreadable replay fails before anything is served), then
:meth:`LiveRun.serve` runs the source, the pipeline and the web server (uvicorn) on one
asyncio loop until the replay ends (``exit_at_end``), :meth:`LiveRun.stop` is called, or
SIGINT/SIGTERM arrives; the archive is then closed with everything written.
"""

from __future__ import annotations

import asyncio
import contextlib
import socket
import time
from collections.abc import AsyncIterator, Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import uvicorn

from cutforce.estimation.design import EstimatorSettings
from cutforce.estimation.estimator import StreamingEstimator
from cutforce.friction.map import FrictionMap
from cutforce.live.archive import FLUSH_INTERVAL, Archive, run_folder_name
from cutforce.live.frames import Block
from cutforce.live.mqtt import MqttLink, MqttSource
from cutforce.live.outputs import JsonLinesSink
from cutforce.live.pipeline import EventSink, LivePipeline, MonitorFactory
from cutforce.live.server import LiveHub, create_app
from cutforce.live.sources import BLOCK_DURATION, ReplaySource, SourceSpec, UdpSource
from cutforce.machine import Machine
from cutforce.stage import StageParameters
from cutforce.trace import Trace

__all__ = ["DEFAULT_PORT", "LiveRun", "LiveSettings"]

DEFAULT_PORT = 8050


@dataclass(frozen=True)
class LiveSettings:
    """Everything one live run needs.

    Parameters
    ----------
    machine : Machine
        Catalog data and ``[signals]`` (scales of the frames, the replay's mapping).
    stage : StageParameters
    friction : FrictionMap or None
    settings : EstimatorSettings
    spindle_speed : float
        [min⁻¹].
    flutes : int
    source : SourceSpec
    host : str
        Address the page is served on (127.0.0.1: this computer only).
    port : int
        0 picks a free one.
    events : Path, optional
        JSON-lines file the events are appended to.
    archive : Path, optional
        Archive folder (a run folder is made in it).
    exit_at_end : bool
        End when a replay ends.
    rate : float
        Replay speed.
    monitors : MonitorFactory, optional
    kinds : tuple of str
        Event kinds the page shows a state for from the start.
    run_info : dict
        What ran (``run.json`` of the archive, the page's header).
    """

    machine: Machine
    stage: StageParameters
    friction: FrictionMap | None
    settings: EstimatorSettings
    spindle_speed: float
    flutes: int
    source: SourceSpec
    host: str = "127.0.0.1"
    port: int = DEFAULT_PORT
    events: Path | None = None
    archive: Path | None = None
    exit_at_end: bool = False
    rate: float = 1.0
    monitors: MonitorFactory | None = None
    kinds: tuple[str, ...] = ()
    run_info: dict[str, Any] = field(default_factory=dict)


class _Server(uvicorn.Server):
    """uvicorn without its own signal handling (the run handles SIGINT and SIGTERM)."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        yield


async def _gathered(blocks: AsyncIterator[Block], queue_of: Any, wait: float
                    ) -> AsyncIterator[Block]:  # fmt: skip
    """Join blocks that arrive within ``wait`` s of the first (fewer, larger pipeline steps)."""
    async for block in blocks:
        queue = queue_of()
        if queue is None:
            yield block
            continue
        parts = [block]
        deadline = time.monotonic() + wait
        while (left := deadline - time.monotonic()) > 0:
            try:
                nxt = await asyncio.wait_for(queue.get(), left)
            except TimeoutError:
                break
            if nxt.restart:
                yield _joined(parts)
                parts = [nxt]
                break
            parts.append(nxt)
        yield _joined(parts)


def _joined(parts: list[Block]) -> Block:
    if len(parts) == 1:
        return parts[0]
    traces = [p.trace for p in parts]
    names = ("time", "current", "motor_angle", "table_position")
    joined = Trace(*(np.concatenate([getattr(t, n) for t in traces]) for n in names),
                   meta=traces[0].meta)  # fmt: skip
    return Block(joined, parts[-1].entered, parts[0].restart, parts[0].reason)


class LiveRun:
    """A live run, built and ready to serve (see the module docstring).

    Parameters
    ----------
    settings : LiveSettings
    log : callable
        Receives the lines to show the user (the URL, the end, a monitor's error).
    """

    def __init__(self, settings: LiveSettings, log: Callable[[str], None] = print) -> None:
        self.settings = s = settings
        self.log = log
        mapping = s.machine.signals
        self.link: MqttLink | None = None
        self._closables: list[Any] = []
        if s.source.kind == "replay":
            assert s.source.path is not None
            self.source: Any = ReplaySource(s.source.path, mapping, s.rate)
        elif s.source.kind == "udp":
            self.source = UdpSource(s.source.host, s.source.port, mapping)
        else:
            self.link = MqttLink(s.source.host, s.source.port, s.source.topic)
            self.source = MqttSource(self.link, mapping)
        sinks: list[EventSink] = []
        if s.events is not None:
            sink = JsonLinesSink(s.events)
            sinks.append(sink)
            self._closables.append(sink)
        if self.link is not None:
            sinks.append(self.link)
        self.started = time.time()
        archive = None
        if s.archive is not None:
            s.archive.mkdir(parents=True, exist_ok=True)
            self.archive_folder: Path | None = s.archive / run_folder_name(self.started)
            archive = Archive(self.archive_folder, {**s.run_info, "started": self.started},
                              time.monotonic)  # fmt: skip
        else:
            self.archive_folder = None
        rate = s.rate if s.source.kind == "replay" else 1.0
        self.pipeline = LivePipeline(
            StreamingEstimator(s.stage, s.friction, s.settings), s.spindle_speed, s.flutes,
            monitors=s.monitors, sinks=sinks, archive=archive, rate=rate, kinds=s.kinds,
        )  # fmt: skip
        self.pipeline.warm_up()
        config = {**s.run_info, "source": self.source.description,
                  "spindle_speed": s.spindle_speed, "flutes": s.flutes,
                  "method": s.settings.method, "rate": rate, "kinds": list(s.kinds)}  # fmt: skip
        self.hub = LiveHub(self.pipeline, config, self._health)
        family = socket.AF_INET6 if ":" in s.host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((s.host, s.port))  # a busy port fails here, before anything runs
        self._sock.listen(64)  # browsers may connect at once; served once uvicorn runs
        self.port = self._sock.getsockname()[1]
        config_uv = uvicorn.Config(create_app(self.hub), log_level="warning", lifespan="off",
                                   ws="websockets-sansio", timeout_graceful_shutdown=2)  # fmt: skip
        self.server = _Server(config_uv)
        self._stop: asyncio.Event | None = None
        self.ended = False

    @property
    def url(self) -> str:
        """The page's address."""
        host = self.settings.host
        shown = "127.0.0.1" if host in ("0.0.0.0", "") else f"[{host}]" if ":" in host else host
        return f"http://{shown}:{self.port}/"

    def _health(self) -> dict[str, Any]:
        src = self.source
        out = {"source": src.description, "source_ended": bool(src.ended),
               "frames": src.counters.to_dict(), "backlog": getattr(src, "backlog", 0)}
        if self.link is not None:
            out["mqtt"] = self.link.health()
        return out

    def stop(self) -> None:
        """Ask the run to end (thread-safe only from the loop; signals call it)."""
        if self._stop is not None:
            self._stop.set()

    async def _consume(self) -> None:
        def queue_of() -> Any:
            return getattr(self.source, "queue", None)

        shown = ""
        async for block in _gathered(self.source.blocks(), queue_of, BLOCK_DURATION):
            self.pipeline.feed(block)
            error = self.pipeline.counters.last_monitor_error
            if error != shown:  # a refused reference, say: the user must see why
                self.log(f"monitor error: {error}")
                shown = error
        self.ended = True
        self.log(f"replay ended: {self.pipeline.counters.samples} samples,"
                 f" {self.pipeline.counters.events} events")
        if self.pipeline.archive is not None:
            self.pipeline.archive.flush()
        if self.settings.exit_at_end:
            self.stop()

    async def _flusher(self) -> None:
        archive = self.pipeline.archive
        while archive is not None:
            await asyncio.sleep(FLUSH_INTERVAL / 2)
            archive.maybe_flush()

    async def serve(self) -> None:
        """Run until the replay ends (``exit_at_end``), :meth:`stop`, SIGINT or SIGTERM."""
        import signal

        loop = asyncio.get_running_loop()
        self._stop = asyncio.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            with contextlib.suppress(NotImplementedError, RuntimeError):
                loop.add_signal_handler(sig, self.stop)
        web = asyncio.create_task(self.server.serve(sockets=[self._sock]))
        tasks = [asyncio.create_task(self._consume()), asyncio.create_task(self._flusher())]
        self.log(f"live view on {self.url} (source {self.source.description}); Ctrl-C ends")
        try:
            stop = asyncio.create_task(self._stop.wait())
            done, _ = await asyncio.wait([stop, web, *tasks[:1]],
                                         return_when=asyncio.FIRST_COMPLETED)  # fmt: skip
            for t in done:  # a failure in the pipeline or the server ends the run with it
                if t is not stop and t.exception() is not None:
                    raise t.exception()  # type: ignore[misc]
            if tasks[0] in done and not self.settings.exit_at_end:
                await stop  # the replay ended: keep serving until asked to stop
        finally:
            self.hub.closing = True
            self.server.should_exit = True
            for t in tasks:
                t.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await asyncio.wait_for(web, 5.0)
            for sig in (signal.SIGINT, signal.SIGTERM):
                with contextlib.suppress(NotImplementedError, RuntimeError):
                    loop.remove_signal_handler(sig)
            self.close()

    def close(self) -> None:
        """Close the source, the bus, the files and the archive (idempotent)."""
        self.source.close()
        if self.link is not None:
            self.link.close()
            self.link = None
        for c in self._closables:
            c.close()
        self._closables = []
        self.pipeline.close()
        with contextlib.suppress(OSError):
            self._sock.close()
