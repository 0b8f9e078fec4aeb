"""The live command end to end: replays, UDP and MQTT frames, the archive after a crash, the page.

All traffic stays on 127.0.0.1; every wait is bounded. The stage, friction map and the
replayed cut are the live demo's files, made once for a 6 s cut (:func:`prepare_live_demo`).
The command runs the tool monitors (:mod:`cutforce.live.monitors`) on the demo's cut, in which a
flute breaks half-way; elsewhere monitors are test-only objects with the ToolMonitor interface
(tests/live_helpers.py), to place an alarm where a test needs it.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import paho.mqtt.client as paho
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner
from live_helpers import (
    Running,
    chromium_page,
    free_port,
    get_json,
    limit_monitors,
    mosquitto,
    wait_for,
)

from cutforce import cli
from cutforce.estimation import EstimatorSettings, estimate_force
from cutforce.friction import load_friction
from cutforce.identification.stage_file import load_stage
from cutforce.io import load_trace
from cutforce.live import (
    LiveSettings,
    latest_run,
    monitor_kinds,
    parse_source,
    read_archive,
    tool_monitors,
)
from cutforce.live.frames import encode_frame
from cutforce.live_demo import prepare_live_demo
from cutforce.machine import load_machine
from cutforce.monitoring import (
    DEFAULT_CONFIG,
    ProcessInfo,
    TeachIn,
    monitor_estimate,
    monitor_input,
    read_monitor_input,
)

DOCS = Path(__file__).resolve().parents[1] / "docs"
Q_MOTOR = 2 * math.pi / 131072  # the demo machine's encoders: 17 bit, 20 nm
Q_TABLE = 20e-9


@pytest.fixture(scope="module")
def demo(tmp_path_factory):
    files, _ = prepare_live_demo(tmp_path_factory.mktemp("live-demo"), duration=6.0)
    machine = load_machine(files.machine)
    # the machine file a PLC sending encoder counts would have
    frames_machine = files.folder / "machine-frames.toml"
    frames_machine.write_text(
        files.machine.read_text().split("\n[signals]")[0]
        + "\n[signals]\nsample_period = 5e-05\n"
        f'motor_angle = {{ column = "motor_counts", scale = {Q_MOTOR!r} }}\n'
        f'table_position = {{ column = "table_counts", scale = {Q_TABLE!r} }}\n')
    return {"files": files, "machine": machine, "stage": load_stage(files.stage, machine),
            "friction": load_friction(files.friction), "trace": load_trace(files.cut),
            "frames_machine": frames_machine}


def settings(demo, source, **kw):
    machine = kw.pop("machine", demo["machine"])
    return LiveSettings(machine=machine, stage=demo["stage"], friction=demo["friction"],
                        settings=EstimatorSettings.for_machine(machine, demo["files"].method),
                        spindle_speed=7000.0,
                        flutes=2, source=parse_source(source), port=0, **kw)


def frames_of(trace, n=200, start=0, seq0=0):
    """The trace as frames of n samples, encoder positions as int32 counts."""
    out = []
    for k, a in enumerate(range(start, len(trace), n)):
        piece = trace.slice(a, min(a + n, len(trace)))
        out.append(encode_frame(
            seq0 + k, float(piece.time[0]), trace.sample_period,
            piece.current.astype(np.float32),
            np.round(piece.motor_angle / Q_MOTOR).astype(np.int64),
            np.round(piece.table_position / Q_TABLE).astype(np.int64)))
    return out


# -- the command in a subprocess ---------------------------------------------------------


class Command:
    """``cutforce live ...`` in a subprocess; its output lines collected."""

    def __init__(self, args, cwd):
        self.proc = subprocess.Popen([sys.executable, "-m", "cutforce", "live", *args],
                                     cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)
        self.lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()
        line = wait_for(lambda: next((x for x in self.lines if "live view on" in x), None)
                        or (self.proc.poll() is not None and "exited"), 60, "the page's address")
        assert line != "exited", "\n".join(self.lines)
        self.url = line.split("live view on ")[1].split()[0]

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def status(self):
        return get_json(self.url + "api/status")

    def wait(self, timeout):
        try:
            return self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(5)


def cli_args(demo, source, *extra):
    f = demo["files"]
    return ["--machine", str(extra_machine(demo, source)), "--stage", str(f.stage),
            "--friction", str(f.friction), "--method", f.method, "--spindle-speed", "7000",
            "--flutes", "2", "--source", source, "--port", "0", *extra]


def extra_machine(demo, source):
    return demo["frames_machine"] if source.startswith("udp") else demo["files"].machine


def test_a_replay_at_real_time_drops_no_sample(demo, tmp_path):
    """The shorter run of the 10-minute target: every sample of the file estimated and kept."""
    cmd = Command(cli_args(demo, f"replay:{demo['files'].cut}", "--archive", "arch",
                           "--events", "events.jsonl", "--exit-at-end"), tmp_path)
    assert cmd.wait(60) == 0, "\n".join(cmd.lines)
    run = read_archive(latest_run(tmp_path / "arch"))
    trace = demo["trace"]
    assert run.estimate.num_rows == len(trace)
    np.testing.assert_allclose(np.diff(run.estimate.column("time").to_numpy()),
                               trace.sample_period, rtol=1e-6)
    assert run.breaks.column("reason").to_pylist() == ["start"]
    assert run.run["method"] == "kalman"
    assert run.run["friction"].endswith(".parquet")
    # the tool monitors ran: the flute that breaks half-way is the one alarm, in time
    events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    broke = demo["files"].breakage_time
    assert [(e["kind"], e["severity"]) for e in events] == [("breakage", "alarm")], events
    rev = 60.0 / 7000.0
    assert broke - 0.1 * rev <= events[0]["time"] <= broke + rev
    assert events[0]["detected_at"] - broke <= 2 * rev
    assert run.events.num_rows == 1
    assert any(f"{len(trace)} samples" in x for x in cmd.lines)


def test_the_archive_survives_sigkill_up_to_the_last_second(demo, tmp_path):
    cmd = Command(cli_args(demo, f"replay:{demo['files'].cut}", "--archive", "arch"), tmp_path)
    wait_for(lambda: cmd.status()["health"]["estimated"] >= 50_000, 20, "2.5 s of samples")
    estimated = cmd.status()["health"]["estimated"]
    os.kill(cmd.proc.pid, signal.SIGKILL)
    assert cmd.wait(10) == -signal.SIGKILL
    folder = latest_run(tmp_path / "arch")
    for path in (folder / "estimate").glob("*.parquet"):  # every file written is whole
        pq.read_table(path)
    rows = read_archive(folder).estimate
    assert estimated - 20_000 <= rows.num_rows <= estimated + 5_000  # at most 1 s lost
    t = rows.column("time").to_numpy()
    np.testing.assert_allclose(np.diff(t), 50e-6, rtol=1e-6)  # in order, nothing doubled


def test_a_udp_source_and_ctrl_c_ends_cleanly_with_everything_archived(demo, tmp_path):
    port = free_port()
    cmd = Command(cli_args(demo, f"udp://127.0.0.1:{port}", "--archive", "arch"), tmp_path)
    frames = frames_of(demo["trace"].slice(0, 20_000), n=100)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for k, f in enumerate(frames):
            s.sendto(f, ("127.0.0.1", port))
            if k % 10 == 9:
                time.sleep(0.005)
    wait_for(lambda: cmd.status()["health"]["estimated"] == 20_000, 20, "all samples")
    cmd.proc.send_signal(signal.SIGINT)
    assert cmd.wait(15) == 0, "\n".join(cmd.lines)
    run = read_archive(latest_run(tmp_path / "arch"))
    assert run.estimate.num_rows == 20_000
    # the same estimate as the batch estimate of the same samples (counts scaled back exactly)
    batch = estimate_force(demo["trace"].slice(0, 20_000), demo["stage"], demo["friction"],
                           EstimatorSettings.for_machine(demo["machine"], demo["files"].method))
    np.testing.assert_allclose(run.estimate.column("time").to_numpy(), batch.time, atol=1e-9)
    np.testing.assert_allclose(run.estimate.column("force").to_numpy(), batch.force,
                               rtol=1e-4, atol=1e-3)
    np.testing.assert_allclose(run.estimate.column("friction_margin").to_numpy(),
                               batch.friction_margin, rtol=1e-6)  # float32 in the archive


# -- in this process (a run in a thread) -----------------------------------------------------


def test_lost_late_and_restarted_udp_frames_are_counted_marked_and_the_stream_resumes(demo):
    port = free_port()
    made = []
    live = Running(settings(demo, f"udp://127.0.0.1:{port}", machine=load_machine(
        demo["frames_machine"]), monitors=limit_monitors(1e9, made=made)))
    try:
        frames = frames_of(demo["trace"].slice(0, 4000), n=200)  # 20 frames
        order = [*range(0, 5), 6, 5, *range(7, 20)]  # 5 comes after 6: lost, then late
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for k in order:
                s.sendto(frames[k], ("127.0.0.1", port))
                time.sleep(0.002)
            wait_for(lambda: live.status()["health"]["frames"]["frames"] == 19, 10, "19 frames")
            time.sleep(0.7)  # silence, then the sender starts over from frame 0
            for f in frames[:5]:
                s.sendto(f, ("127.0.0.1", port))
                time.sleep(0.002)
            # frames are counted when they arrive, estimated when the pipeline has had them
            h = wait_for(lambda: (h := live.status()["health"])["frames"]["frames"] == 24
                         and h["estimated"] == 24 * 200 and h, 10, "24 frames estimated")
        assert h["frames"]["lost"] == 1
        assert h["frames"]["late"] == 1
        assert h["frames"]["restarts"] == 2
        assert h["breaks"] == 2
        assert h["estimated"] == 24 * 200
        assert h["stream"] == 2
        assert len(made) == 2  # the warm-up's (before serving) and the run's
        assert made[-1].resets == 2  # the monitors start over at each break
        assert h["source"] == f"udp://127.0.0.1:{port}"
    finally:
        live.stop()


def test_mqtt_frames_in_events_out_and_the_broker_may_go_and_come_back(demo):
    port = free_port()
    topic = "cutforce/test/mill"
    trace = demo["trace"]
    received, status = [], []

    def on_message(client, userdata, message):
        (received if message.topic.endswith("/events") else status).append(message.payload)

    with mosquitto(port) as broker:
        live = Running(settings(demo, f"mqtt://127.0.0.1:{port}/{topic}", machine=load_machine(
            demo["frames_machine"]), monitors=limit_monitors(30.0)))
        watcher = paho.Client(paho.CallbackAPIVersion.VERSION2)
        watcher.on_message = on_message
        watcher.connect("127.0.0.1", port)
        watcher.subscribe([(topic + "/events", 1), (topic + "/status", 1)])
        watcher.loop_start()
        sender = paho.Client(paho.CallbackAPIVersion.VERSION2)
        sender.connect("127.0.0.1", port)
        sender.loop_start()
        try:
            wait_for(lambda: live.status()["health"]["mqtt"]["connected"], 10, "the link")
            frames = frames_of(trace.slice(0, 30_000), n=500)
            for f in frames[:30]:
                sender.publish(topic, f, qos=1).wait_for_publish(5)
            h = wait_for(lambda: (h := live.status()["health"])["samples"] == 15_000 and h, 10,
                         "the first 15 000 samples")
            assert h["breaks"] == 0
            assert h["frames"]["lost"] == 0
            events = live.run.pipeline.alarms.events
            assert events, "the cut's force crosses 30 N"
            wait_for(lambda: len(received) == len(events), 10, "the events on TOPIC/events")
            sent = [json.loads(p) for p in received]
            assert [e["time"] for e in sent] == [e["time"] for e in events]
            assert sent[0]["kind"] == "overload"
            assert sent[0]["threshold"] == 30.0
            assert b"online" in status
            # the broker goes away and comes back on the same port
            broker.terminate()
            broker.wait(5)
            sender.loop_stop()
            watcher.loop_stop()
            wait_for(lambda: not live.status()["health"]["mqtt"]["connected"], 10, "disconnect")
            with mosquitto(port):
                wait_for(lambda: live.status()["health"]["mqtt"]["connected"], 15, "reconnect")
                again = paho.Client(paho.CallbackAPIVersion.VERSION2)
                again.connect("127.0.0.1", port)
                again.loop_start()
                for f in frames[30:]:
                    again.publish(topic, f, qos=1).wait_for_publish(5)
                h = wait_for(lambda: (h := live.status()["health"])["samples"] == 30_000 and h,
                             10, "the samples after the broker came back")
                again.loop_stop()
                assert h["mqtt"]["connects"] == 2
                assert h["breaks"] == 0  # frames continue: the stream is continuous
        finally:
            live.stop()
            for client in (sender, watcher):
                client.loop_stop()


def test_the_page_loads_updates_shows_the_alarm_in_time_and_survives_a_reload(demo, tmp_path):
    made = []
    live = Running(settings(demo, f"replay:{demo['files'].cut}",
                            monitors=limit_monitors(30.0, armed_after=math.inf, made=made)))
    try:
        with chromium_page() as (page, errors):
            page.goto(live.run.url)
            page.wait_for_function("window.cutforce.updates > 20")
            armed = live.run.pipeline.newest_time + 0.2
            made[-1].armed_after = armed  # the alarm comes while the page watches
            header = page.evaluate("window.cutforce.lastHeader")
            assert header["arrays"][0][0] == "min"
            assert header["arrays"][0][1] > 500
            lat = page.evaluate("window.cutforce.latency")
            assert lat["n"] > 20
            # the page's clock is synced to the command's by its fastest ping: latencies are
            # known to within half that round trip (a few ms; more on a loaded machine)
            sync = lat["rtt"] / 2000.0  # [s]
            assert lat["p50"] > -sync
            assert lat["p95"] > -sync
            # the alarm of the (test) monitor: listed, bannered, within 0.5 s of its time
            page.wait_for_function("window.cutforce.alarms.length > 0", timeout=15_000)
            alarm = page.evaluate("window.cutforce.alarms[0]")
            assert alarm["kind"] == "overload"
            assert alarm["time"] > armed - 0.01
            assert -sync < alarm["shown_latency"] <= 0.5
            assert page.locator("#alarms tbody tr[data-kind=overload]").count() >= 1
            assert page.locator("#banner").is_visible()
            assert "test monitor: force above 30 N" in page.locator("#banner-text").inner_text()
            page.click("#windows button[data-window='0.2']")
            page.wait_for_function(
                "Math.abs(window.cutforce.lastHeader.end - window.cutforce.lastHeader.start"
                " - 0.2) < 1e-6")
            time.sleep(0.5)
            target = tmp_path / "live.png"
            page.screenshot(path=str(target))
            assert target.stat().st_size > 20_000
            # the browser goes and comes back: the command goes on, the page resumes
            before = live.status()["health"]["samples"]
            page.reload()
            page.wait_for_function("window.cutforce.updates > 5")
            assert page.evaluate("window.cutforce.alarms.length") >= 1  # the list is kept
            health = live.status()["health"]
            # the command went on: more samples, unless the 6 s replay ended meanwhile (a
            # loaded machine draws slowly)
            assert health["samples"] > before or health["source_ended"]
            assert errors == []
        page_reports = live.run.hub.reports
        assert len(page_reports) == 2
        assert page_reports[0]["updates"] > 20
    finally:
        live.stop()
    assert made
    assert not live.run.pipeline.counters.refused


def test_a_breaking_flute_is_an_alarm_on_the_page_within_half_a_second(demo, tmp_path):
    """The real tool monitors on the replayed cut: the page lists the breakage in time."""
    broke = demo["files"].breakage_time
    # the browser starts first: the replay runs at 1x from the command's start, and a loaded
    # machine can take seconds to launch Chromium (the page must see the cut before the break)
    with chromium_page() as (page, errors):
        live = Running(settings(demo, f"replay:{demo['files'].cut}",
                                monitors=tool_monitors(ProcessInfo(7000.0, 2)),
                                kinds=("breakage", "chipping", "chatter")))
        try:
            page.goto(live.run.url)
            page.wait_for_function("window.cutforce.updates > 5")
            assert live.run.pipeline.newest_time < broke, "the page came too late to watch"
            page.wait_for_function("window.cutforce.alarms.length > 0", timeout=20_000)
            alarm = page.evaluate("window.cutforce.alarms[0]")
            assert alarm["kind"] == "breakage"
            rev = 60.0 / 7000.0
            assert broke - 0.1 * rev <= alarm["time"] <= broke + rev
            sync = page.evaluate("window.cutforce.latency")["rtt"] / 2000.0
            assert -sync < alarm["shown_latency"] <= 0.5
            assert page.locator("#alarms tbody tr[data-kind=breakage]").count() == 1
            flute = live.run.pipeline.alarms.events[0]["data"]["flute"]
            assert f"flute {flute} lost" in page.locator("#banner-text").inner_text()
            # the bars are the monitors' teeth: the flute the alarm names cuts the least
            time.sleep(0.3)
            teeth = live.run.pipeline.view.tooth_peaks()
            assert len(teeth.peak) >= 8
            broken = teeth.flute == flute
            assert np.nanmean(teeth.peak[broken]) < 0.7 * np.nanmean(teeth.peak[~broken])
            assert f"flute {flute}</b>" in page.locator("#teeth-note").inner_html()
            assert errors == []
            time.sleep(0.5)
            target = tmp_path / "live.png"
            page.screenshot(path=str(target))
            assert target.stat().st_size > 20_000
            if os.environ.get("CUTFORCE_DOCS_SCREENSHOT") == "1":  # docs/live.png, on request
                shutil.copyfile(target, DOCS / "live.png")
        finally:
            live.stop()
    assert [e["kind"] for e in live.run.pipeline.alarms.events] == ["breakage"]


def test_the_breakage_alarm_names_the_flute_that_stopped_cutting(demo):
    """The alarm's flute is the one whose teeth (the monitors' own windows) lose their cut."""
    trace = demo["trace"]
    settings = EstimatorSettings.for_machine(demo["machine"], demo["files"].method)
    estimate = estimate_force(trace, demo["stage"], demo["friction"], settings)
    result = monitor_estimate(monitor_input(trace, estimate), ProcessInfo(7000.0, 2),
                              sample_period=estimate.sample_period, delay=estimate.delay)
    alarm = result.of_kind("breakage")[0]
    teeth = result.teeth
    after = (teeth.end > alarm.time + 0.05) & (teeth.end < alarm.time + 0.3)
    means = [np.nanmean(teeth.mean[after & (teeth.flute == k)]) for k in (0, 1)]
    assert alarm.data["flute"] == int(np.argmin(means)), means
    assert min(means) < 0.3 * max(means)


def test_the_sender_in_docs_live_md_feeds_a_udp_source(demo):
    text = (DOCS / "live.md").read_text(encoding="utf-8")
    code = text.split("A sender in Python", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    namespace: dict = {}
    exec(compile(code, "docs/live.md", "exec"), namespace)
    port = free_port()
    live = Running(settings(demo, f"udp://127.0.0.1:{port}",
                            machine=load_machine(demo["frames_machine"])))
    try:
        trace = demo["trace"].slice(0, 10_000)
        namespace["send_frames"](trace.current, np.round(trace.motor_angle / Q_MOTOR),
                                 np.round(trace.table_position / Q_TABLE), port=port,
                                 t0=float(trace.time[0]), paced=True)
        h = wait_for(lambda: (h := live.status()["health"])["estimated"] == 10_000 and h, 10,
                     "the documented sender's samples")
        assert h["frames"]["frames"] == 100
        assert h["frames"]["lost"] == h["frames"]["malformed"] == h["breaks"] == 0
    finally:
        live.stop()


@pytest.fixture(scope="module")
def demo_reference(demo, tmp_path_factory):
    """The demo's cut taught as one good part, saved as ``cutforce monitor --save-reference``."""
    f = demo["files"]
    est = EstimatorSettings.for_machine(demo["machine"], f.method)
    read = read_monitor_input(f.cut, demo["machine"], demo["stage"], est, demo["friction"])
    result = monitor_estimate(read.data, ProcessInfo(7000.0, 2),
                              sample_period=read.sample_period, delay=read.delay)  # fmt: skip
    return TeachIn([result.part], DEFAULT_CONFIG).save(
        tmp_path_factory.mktemp("reference") / "reference.json")


def edited_reference(path, target, edit):
    data = json.loads(path.read_text())
    edit(data)
    target.write_text(json.dumps(data))
    return target


def run_with_reference(demo, reference_path):
    """Replay the demo's cut (4x) against a reference file; return the run, its status, lines."""
    process = ProcessInfo(7000.0, 2)
    reference = TeachIn.load(reference_path, DEFAULT_CONFIG)
    live = Running(settings(demo, f"replay:{demo['files'].cut}", rate=4.0,
                            monitors=tool_monitors(process, reference=reference),
                            kinds=monitor_kinds(process, reference)))  # fmt: skip
    try:
        wait_for(lambda: live.run.ended, 60, "the end of the replay")
        status = live.status()
    finally:
        live.stop()
    return live, status


def test_a_taught_reference_judges_the_stream_live(demo, demo_reference, tmp_path):
    """Envelopes on the live stream: a reference that cut twice as hard flags the cut."""

    def harder(d):  # twice the level, a band of many parts (one part's band is wide)
        d.update(parts=20, mean=[None if v is None else 2.0 * v for v in d["mean"]],
                 bin_spread=[0.0 if v is None else 0.1 * v for v in d["mean"]])  # fmt: skip

    harder = edited_reference(demo_reference, tmp_path / "harder.json", harder)
    live, status = run_with_reference(demo, harder)
    assert {"air_cut", "envelope"} <= set(status["config"]["kinds"])
    assert status["health"]["last_monitor_error"] == ""
    kinds = [e["kind"] for e in live.run.pipeline.alarms.events]
    assert "envelope" in kinds, kinds
    assert "breakage" in kinds, kinds
    envelope = next(e for e in live.run.pipeline.alarms.events if e["kind"] == "envelope")
    assert "below the taught band" in envelope["detail"]
    assert not any("monitor error" in x for x in live.lines)
    # the reference as taught: the same cut stays inside its band
    live, status = run_with_reference(demo, demo_reference)
    assert status["health"]["last_monitor_error"] == ""
    assert [e["kind"] for e in live.run.pipeline.alarms.events] == ["breakage"]


def test_a_reference_of_another_path_is_shown_and_the_stream_judged_without_it(
    demo, demo_reference, tmp_path
):
    shifted = edited_reference(demo_reference, tmp_path / "shifted.json", lambda d: d[
        "profile"].update(start=d["profile"]["start"] + 5e-3))  # fmt: skip
    live, status = run_with_reference(demo, shifted)
    error = status["health"]["last_monitor_error"]
    assert "reference is from another program: it starts at" in error
    assert any(x.startswith("monitor error: ") and "it starts at" in x for x in live.lines)
    # the first-part monitors went on: the breaking flute is still the alarm
    assert [e["kind"] for e in live.run.pipeline.alarms.events] == ["breakage"]


def test_live_refuses_a_reference_of_another_spindle_speed_before_serving(demo, demo_reference,
                                                                          tmp_path):  # fmt: skip
    other = edited_reference(demo_reference, tmp_path / "other.json",
                             lambda d: d.update(spindle_speed=8000.0))  # fmt: skip
    result = CliRunner().invoke(cli.main, ["live", *cli_args(
        demo, f"replay:{demo['files'].cut}", "--reference-file", str(other))])  # fmt: skip
    assert result.exit_code == 1, result.output
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    assert "other.json" in line
    assert "spindle speed 7000 min^-1, the reference's 8000 min^-1" in line
