"""What the live tests share: a test-only monitor, a broker, a browser, a run in a thread.

Chromium (the OS package) and Mosquitto must be installed: a test that needs one fails,
naming the package, unless ``CUTFORCE_SKIP_BROWSER=1`` or ``CUTFORCE_SKIP_MQTT=1`` says to
skip it on this machine (never by default: CI installs both).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import os
import shutil
import socket
import subprocess
import tempfile
import threading
import time
import urllib.request
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest

from cutforce.live import LiveRun, LiveSettings

CHROMIUM = os.environ.get("CUTFORCE_CHROMIUM", "/usr/bin/chromium")
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


@dataclass(frozen=True)
class LimitEvent:
    time: float
    kind: str
    severity: str
    value: float
    threshold: float
    detail: str
    detected_at: float

    def to_dict(self) -> dict:
        return {"time": self.time, "kind": self.kind, "severity": self.severity,
                "value": self.value, "threshold": self.threshold, "detail": self.detail,
                "detected_at": self.detected_at, "data": {"unit": "N"}}


@dataclass
class LimitMonitor:
    """Test monitor: an event when the valid force rises above ``limit``, then quiet.

    It has the interface of ``cutforce.monitoring.ToolMonitor`` (``process(chunk)`` with
    ``time``, ``force``, ``valid``, ``table_position``; ``reset()``). Nothing before
    ``armed_after`` [s, the chunk's clock] counts; after an event the next one may come
    ``hold`` seconds later.
    """

    limit: float
    delay: float = 0.0
    armed_after: float = -np.inf
    hold: float = 1.0
    next_allowed: float = -np.inf
    resets: int = 0
    chunks: list = field(default_factory=list)

    def process(self, chunk) -> list[LimitEvent]:
        self.chunks.append(len(chunk))
        out = []
        over = (chunk.force > self.limit) & chunk.valid & (chunk.time > self.armed_after)
        for k in np.flatnonzero(over):
            t = float(chunk.time[k])
            if t >= self.next_allowed:
                out.append(LimitEvent(t, "overload", "alarm", float(chunk.force[k]), self.limit,
                                      f"test monitor: force above {self.limit:g} N",
                                      t + self.delay))
                self.next_allowed = t + self.hold
        return out

    def reset(self) -> None:
        self.resets += 1
        self.next_allowed = -np.inf


def limit_monitors(limit: float, armed_after: float = -np.inf, made: list | None = None):
    """A monitor factory for LiveSettings.monitors (the monitors made are put in ``made``)."""

    def factory(sample_period, delay):
        m = LimitMonitor(limit, delay=delay, armed_after=armed_after)
        if made is not None:
            made.append(m)
        return [m]

    return factory


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def need(tool: str, env: str, package: str) -> str:
    path = (shutil.which(tool) or shutil.which(tool, path="/usr/sbin:/usr/bin")
            or (tool if os.path.isfile(tool) else None))
    if path is None:
        if os.environ.get(env) == "1":
            pytest.skip(f"{tool} not installed ({env}=1)")
        pytest.fail(f"{tool} is not installed: apt-get install {package}"
                    f" (or set {env}=1 to skip this test on this machine)")
    return path


def get_json(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=3) as r:
        return json.load(r)


def wait_for(predicate, timeout: float, what: str, step: float = 0.05):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


class Running:
    """A LiveRun serving in a thread (its own event loop); stop() ends it and joins."""

    def __init__(self, settings: LiveSettings) -> None:
        self.lines: list[str] = []
        self.run = LiveRun(settings, log=self.lines.append)
        self.error: BaseException | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self.thread = threading.Thread(target=self._main, daemon=True)
        self.thread.start()
        wait_for(lambda: self._loop is not None and self.run.server.started, 10, "the server")

    def _main(self) -> None:
        async def go():
            self._loop = asyncio.get_running_loop()
            await self.run.serve()

        try:
            asyncio.run(go())
        except BaseException as exc:
            self.error = exc

    def status(self) -> dict:
        return get_json(self.run.url + "api/status")

    def stop(self) -> None:
        if self._loop is not None and self.thread.is_alive():
            self._loop.call_soon_threadsafe(self.run.stop)
        self.thread.join(15)
        assert not self.thread.is_alive(), "the live run did not stop"
        if self.error is not None:
            raise self.error


@contextlib.contextmanager
def mosquitto(port: int) -> Iterator[subprocess.Popen]:
    """A Mosquitto broker on 127.0.0.1:port, stopped at the end."""
    exe = need("mosquitto", "CUTFORCE_SKIP_MQTT", "mosquitto")
    with tempfile.TemporaryDirectory() as d:
        conf = Path(d) / "mosquitto.conf"
        conf.write_text(f"listener {port} 127.0.0.1\nallow_anonymous true\npersistence false\n")
        proc = subprocess.Popen([exe, "-c", str(conf)], stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
        try:
            def listening():
                with socket.socket() as s:
                    s.settimeout(0.2)
                    return s.connect_ex(("127.0.0.1", port)) == 0

            wait_for(listening, 10, f"mosquitto on port {port}")
            yield proc
        finally:
            proc.terminate()
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


@contextlib.contextmanager
def chromium_page(width: int = 1600, height: int = 900):
    """A page of a headless Chromium (the OS package) driven by Playwright."""
    exe = need(CHROMIUM, "CUTFORCE_SKIP_BROWSER", "chromium")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p, tempfile.TemporaryDirectory() as profile:
        context = p.chromium.launch_persistent_context(
            profile, executable_path=exe, headless=True, args=CHROMIUM_ARGS,
            viewport={"width": width, "height": height})
        try:
            page = context.new_page()
            page.set_default_timeout(30_000)  # bounds only: a loaded machine draws slowly
            errors: list[str] = []
            page.on("pageerror", lambda e: errors.append(str(e)))
            yield page, errors
        finally:
            context.close()
