"""The live view's library parts: frames, joining, the per-chunk estimator, view, pipeline, archive.

Everything here runs in this process without network or browser (those are in
tests/test_live_run.py). The monitor is a test-only object with the ToolMonitor interface.
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest
from live_helpers import LimitMonitor

from cutforce.estimation import StreamingEstimator, estimate_force
from cutforce.io.mapping import SignalMapping
from cutforce.live import archive as arch
from cutforce.live.archive import Archive, read_archive, read_table
from cutforce.live.frames import (
    HEADER,
    MAX_SAMPLES_UDP,
    Block,
    FrameError,
    FrameJoiner,
    decode_frame,
    encode_frame,
)
from cutforce.live.outputs import JsonLinesSink
from cutforce.live.pipeline import LivePipeline
from cutforce.live.sources import parse_source
from cutforce.live.view import LiveView
from cutforce.simulation import load_preset, nominal_stage, simulate
from cutforce.trace import Trace, TraceMeta

T = 50e-6


# -- frames ---------------------------------------------------------------------------------


def test_a_frame_round_trips_with_int32_and_float32_channels():
    cur = np.array([0.5, -1.25, 2.0], dtype=np.float32)
    mot = np.array([1, -2, 2**31 - 1], dtype=np.int32)
    tab = np.array([10, 20, 30], dtype=np.int64)  # sent as int32
    data = encode_frame(7, 1.5, 50e-6, cur, mot, tab)
    assert len(data) == HEADER.size + 12 * 3 == 68
    assert data[:4] == b"CFLV"
    frame = decode_frame(data)
    assert (frame.sequence, frame.time, len(frame)) == (7, 1.5, 3)
    assert frame.sample_period == pytest.approx(50e-6, abs=1e-15)
    np.testing.assert_array_equal(frame.channels[0], cur)
    assert frame.channels[1].dtype == np.dtype("<i4")
    np.testing.assert_array_equal(frame.channels[1], mot)
    np.testing.assert_array_equal(frame.channels[2], [10, 20, 30])
    assert MAX_SAMPLES_UDP == 5456


@pytest.mark.parametrize(("mutate", "message"), [
    (lambda b: b"XXXX" + b[4:], "starts with b'XXXX'"),
    (lambda b: b[:4] + b"\x02\x00" + b[6:], "version 2"),
    (lambda b: b[:-4], "expected 68 bytes"),
    (lambda b: b[:10], "shorter than the 32-byte header"),
    (lambda b: b[:6] + b"\x08\x00" + b[8:], "only bits 0-2"),
])
def test_a_bad_frame_is_refused_saying_why(mutate, message):
    good = encode_frame(0, 0.0, 50e-6, np.zeros(3, np.float32), np.zeros(3, np.int32),
                        np.zeros(3, np.int32))
    with pytest.raises(FrameError, match=message):
        decode_frame(mutate(good))


def _frames(n_frames, n=20, start_seq=0, t0=0.0, counter0=0):
    out = []
    for k in range(n_frames):
        i = np.arange(k * n, (k + 1) * n)
        out.append(encode_frame(start_seq + k, t0 + k * n * T, T,
                                (0.01 * i).astype(np.float32), (counter0 + 3 * i).astype(np.int64),
                                (5 * i).astype(np.int32)))
    return out


def test_consecutive_frames_join_and_the_mapping_scales_them():
    mapping = SignalMapping(sample_period=T, motor_angle={"column": "x", "scale": 1e-3},
                            table_position={"column": "y", "scale": 1e-9})
    joiner = FrameJoiner(mapping, source="udp://test")
    blocks = [joiner.push(f, entered=float(k)) for k, f in enumerate(_frames(3))]
    assert [b.restart for b in blocks] == [True, False, False]
    assert blocks[0].reason == "start"
    t = np.concatenate([b.trace.time for b in blocks])
    np.testing.assert_allclose(np.diff(t), T, rtol=1e-9)
    mot = np.concatenate([b.trace.motor_angle for b in blocks])
    np.testing.assert_allclose(mot, 3e-3 * np.arange(60))
    assert blocks[1].trace.table_position[0] == pytest.approx(100e-9)
    assert joiner.counters.to_dict() == {"frames": 3, "samples": 60, "lost": 0, "late": 0,
                                         "malformed": 0, "restarts": 0, "last_error": ""}


def test_a_lost_frame_breaks_continuity_and_a_late_one_is_dropped():
    f = _frames(5)
    joiner = FrameJoiner()
    assert joiner.push(f[0], 0.0).restart
    b2 = joiner.push(f[2], 0.01)  # frame 1 lost
    assert b2.restart
    assert b2.reason == "1 frame(s) lost"
    assert joiner.push(f[1], 0.011) is None  # it comes late: never joined
    b3 = joiner.push(f[3], 0.012)
    assert not b3.restart
    c = joiner.counters
    assert (c.lost, c.late, c.restarts, c.frames) == (1, 1, 1, 3)


def test_a_time_gap_and_a_restarted_sender_break_continuity():
    joiner = FrameJoiner()
    first = _frames(2)
    joiner.push(first[0], 0.0)
    joiner.push(first[1], 0.001)
    gap = _frames(1, start_seq=2, t0=1.0)[0]  # next sequence number, time jumps by ~1 s
    b = joiner.push(gap, 0.002)
    assert b.restart
    assert b.reason.startswith("time gap of 0.998")
    # the sender restarts from sequence 0 after a silence: a new stream, not late frames
    again = joiner.push(_frames(1)[0], 5.0)
    assert again.restart
    assert again.reason.startswith("sender restarted")
    assert joiner.counters.late == 0
    assert joiner.counters.restarts == 2


def test_int32_counters_are_unwrapped_across_frames():
    joiner = FrameJoiner()
    # counts rise by 3 per sample through 2**31 - 1 -> -2**31
    start = 2**31 - 40
    values = []
    for k in range(3):
        i = np.arange(k * 20, (k + 1) * 20)
        raw = ((start + 3 * i + 2**31) % 2**32 - 2**31).astype(np.int32)
        frame = encode_frame(k, k * 20 * T, T, np.zeros(20, np.float32), raw, raw)
        values.append(joiner.push(frame, float(k)).trace.motor_angle)
    np.testing.assert_array_equal(np.concatenate(values), start + 3.0 * np.arange(60))


def test_a_frame_of_another_sample_period_than_the_machine_file_is_malformed():
    joiner = FrameJoiner(SignalMapping(sample_period=100e-6))
    assert joiner.push(_frames(1)[0], 0.0) is None
    assert joiner.counters.malformed == 1
    assert "the machine file says 0.0001 s" in joiner.counters.last_error


def test_parse_source_forms_and_refusals():
    assert str(parse_source("replay:a/b.parquet")) == "replay:a/b.parquet"
    s = parse_source("udp://127.0.0.1:5005")
    assert (s.kind, s.host, s.port) == ("udp", "127.0.0.1", 5005)
    m = parse_source("mqtt://localhost:1883/shop/mill1/x")
    assert (m.kind, m.port, m.topic) == ("mqtt", 1883, "shop/mill1/x")
    for bad, msg in (("tcp://a:1", "expected replay:FILE"), ("mqtt://a:1883", "MQTT topic"),
                     ("mqtt://a:1883/x/#", "no wildcards"), ("udp://a:0", "not in 1..65535"),
                     ("replay:", "no file")):
        with pytest.raises(ValueError, match=msg):
            parse_source(bad)


# -- the per-chunk estimator ------------------------------------------------------------


@pytest.fixture(scope="module")
def cut():
    cfg = load_preset("paper2016")
    trace = simulate(cfg, "cut", spindle_speed=7000, duration=0.2, seed=3).without_truth()
    return cfg, nominal_stage(cfg), trace


def test_the_streaming_estimator_equals_the_batch_estimate_bit_for_bit(cut):
    _, stage, trace = cut
    batch = estimate_force(trace, stage)
    est = StreamingEstimator(stage)
    with pytest.raises(ValueError, match="after the first chunk"):
        _ = est.delay
    parts = [est.process(trace.slice(a, min(a + 777, len(trace))))
             for a in range(0, len(trace), 777)]
    np.testing.assert_array_equal(np.concatenate([p.force for p in parts]), batch.force)
    np.testing.assert_array_equal(np.concatenate([p.valid for p in parts]), batch.valid)
    np.testing.assert_array_equal(np.concatenate([p.time for p in parts]), batch.time)
    assert est.delay == batch.delay
    assert est.samples_ == len(trace)
    assert est.finish() == len(trace)
    assert est.observer_ is None
    again = est.process(trace.slice(0, 100))  # starts over: start-up invalid again
    assert not again.valid[:10].any()


# -- the view ---------------------------------------------------------------------------------


def _view_with(force, valid=None, speed=6000.0, flutes=2):
    view = LiveView(T, speed, flutes)
    t = np.arange(force.shape[0]) * T
    valid = np.ones(force.shape[0], bool) if valid is None else valid
    for a in range(0, force.shape[0], 1000):  # fed in chunks like the pipeline
        view.append(t[a:a + 1000], force[a:a + 1000], valid[a:a + 1000])
    return view


def test_the_envelope_keeps_a_one_sample_peak_in_a_long_window():
    rng = np.random.default_rng(0)
    force = rng.normal(0.0, 1.0, 200_000)  # 10 s
    force[123_457] = 500.0
    force[45_678] = -400.0
    env = _view_with(force).envelope(10.0, 500, smooth=False)
    assert env.minimum.shape == (500,)
    assert np.nanmax(env.maximum) == pytest.approx(500.0)
    assert np.nanmin(env.minimum) == pytest.approx(-400.0)
    assert env.end - env.start == pytest.approx(10.0)
    # columns sit on multiples of the column width
    assert env.start / (10.0 / 500) == pytest.approx(round(env.start / (10.0 / 500)))
    np.testing.assert_array_equal(env.valid[np.isfinite(env.valid)], 1.0)


def test_the_envelope_of_a_short_window_and_empty_columns():
    view = _view_with(np.arange(4000, dtype=float))
    env = view.envelope(0.1, 4000, smooth=False)  # 25 µs per column: every other one empty
    assert np.isnan(env.minimum).sum() == pytest.approx(2000, abs=2)
    assert np.nanmax(env.maximum) == 3999.0


def test_the_spectrum_finds_a_sine_with_its_amplitude():
    t = np.arange(40_000) * T
    view = _view_with(3.0 * np.sin(2 * np.pi * 250.0 * t) + 10.0)
    spec = view.spectrum()
    k = int(np.argmax(spec.amplitude))
    assert k * spec.frequency_step == pytest.approx(250.0, abs=spec.frequency_step)
    assert spec.amplitude[k] == pytest.approx(3.0, rel=0.15)  # Hann scalloping
    np.testing.assert_allclose(spec.harmonics[:3], [200.0, 400.0, 600.0])  # 6000 min^-1 × 2


def test_tooth_peaks_are_per_tooth_period_with_the_flute():
    # 6000 min^-1, 2 flutes: 5 ms per tooth = 100 samples; flute 1 cuts half as much
    n = 100 * 2 * 20
    k = np.arange(n)
    tooth = k // 100
    force = np.where(tooth % 2 == 0, 40.0, 20.0) * np.sin(np.pi * (k % 100) / 100)
    view = LiveView(T, 6000.0, 2)
    for a in range(0, n, 333):  # the per-tooth logic itself, on the unsmoothed force
        view._teeth(k[a:a + 333] * T, force[a:a + 333], np.ones(len(k[a:a + 333]), bool))
    peaks = view.tooth_peaks()
    assert len(peaks.peak) == 16  # the last 8 revolutions
    np.testing.assert_array_equal(peaks.flute, peaks.tooth % 2)
    np.testing.assert_allclose(peaks.peak[peaks.flute == 0], 40.0, rtol=1e-3)
    np.testing.assert_allclose(peaks.peak[peaks.flute == 1], 20.0, rtol=1e-3)


def test_a_restart_with_the_clock_going_back_keeps_the_display_scrolling():
    view = _view_with(np.zeros(20_000))  # 1 s
    before = view.newest
    shown = view.restart(0.0, wall_elapsed=2.0)  # the sender restarted its clock at 0
    assert shown == pytest.approx(before + 2.0)
    view.append(np.arange(100) * T, np.ones(100), np.ones(100, bool))
    assert view.newest == pytest.approx(before + 2.0 + 99 * T)


# -- the pipeline -------------------------------------------------------------------------


def _blocks(trace, size, entered0=1000.0, restart_at=()):
    for a in range(0, len(trace), size):
        piece = trace.slice(a, min(a + size, len(trace)))
        yield Block(piece, entered0 + float(piece.time[-1]), restart=a == 0 or a in restart_at,
                    reason="start" if a == 0 else "test break")


def test_events_reach_the_archive_the_file_and_the_page_and_a_break_resets(tmp_path, cut):
    _, stage, trace = cut
    monitors = []

    def factory(sample_period, delay):
        assert sample_period == T
        assert delay > 0
        monitors.append(LimitMonitor(limit=45.0, delay=delay))
        return monitors

    sink = JsonLinesSink(tmp_path / "events.jsonl")
    archive = Archive(tmp_path / "run", {"test": True}, clock=lambda: 0.0)
    seen = []
    pipe = LivePipeline(StreamingEstimator(stage), 7000.0, 2, monitors=factory, sinks=[sink],
                        archive=archive, clock=lambda: 2000.0)
    pipe.alarms.listeners.append(seen.append)
    events = []
    for block in _blocks(trace, 200, restart_at=(2000,)):
        events += pipe.feed(block)
    pipe.close()
    sink.close()
    assert events, "the force of the 7000 min^-1 cut crosses 45 N"
    assert seen == events == pipe.alarms.events
    assert monitors[0].resets == 1
    assert pipe.counters.breaks == 1
    lines = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert [x["time"] for x in lines] == [e["time"] for e in events]
    assert lines[0]["detail"] == "test monitor: force above 45 N"
    back = read_archive(tmp_path / "run")
    assert back.events.num_rows == len(events)
    assert back.events.column("kind").to_pylist() == ["overload"] * len(events)
    assert back.estimate.num_rows == len(trace) == pipe.counters.estimated
    assert back.breaks.column("reason").to_pylist() == ["start", "test break"]
    assert back.estimate.column("stream").to_numpy()[[0, 1999, 2000, -1]].tolist() == [0, 0, 1, 1]
    # wall time of an event: when its sample entered
    e = events[0]
    assert e["time_wall"] == pytest.approx(1000.0 + e["time"], abs=1e-6)
    assert pipe.alarms.states() == {"overload": "alarm"}
    pipe.alarms.acknowledge()
    assert pipe.alarms.states() == {"overload": "ok"}
    assert seen[-1] is None  # listeners hear of the acknowledgement


def test_a_chunk_the_estimator_refuses_shows_as_no_estimate_and_the_stream_goes_on(cut):
    _, stage, trace = cut
    pipe = LivePipeline(StreamingEstimator(stage), 7000.0, 2)
    blocks = list(_blocks(trace, 1000))
    pipe.feed(blocks[0])
    bad = Trace(blocks[1].trace.time, blocks[1].trace.current, blocks[1].trace.motor_angle,
                blocks[1].trace.table_position, TraceMeta(sample_period=2 * T))
    pipe.feed(Block(bad, 0.0))
    assert pipe.counters.refused == 1000
    assert "differs from the stream's" in pipe.counters.last_refusal
    pipe.feed(blocks[2])
    assert pipe.counters.estimated == 2000
    assert pipe.stream == 1


# -- the archive ---------------------------------------------------------------------------


def test_the_archive_merges_segments_and_a_crash_between_leaves_every_row_once(tmp_path,
                                                                              monkeypatch):
    monkeypatch.setattr(arch, "MERGE_FILES", 3)
    archive = Archive(tmp_path / "run", {}, clock=lambda: 0.0)
    for k in range(7):
        archive.add_estimate(np.arange(10.0) + 10 * k, np.zeros(10, np.float32),
                             np.ones(10, bool), np.zeros(10), 0)
        archive.flush()
    archive.close()
    names = sorted(p.name for p in (tmp_path / "run" / "estimate").iterdir())
    assert names == ["rows-000000000000-000000000030.parquet",
                     "rows-000000000030-000000000060.parquet",
                     "rows-000000000060-000000000070.parquet"]
    # a crash after the merged file was renamed and before the small ones were removed
    folder = tmp_path / "run" / "estimate"
    table = pq.read_table(folder / names[0])
    pq.write_table(table.slice(10, 10), folder / "rows-000000000010-000000000020.parquet")
    back = read_table(folder, arch.ESTIMATE_SCHEMA)
    np.testing.assert_array_equal(back.column("time").to_numpy(), np.arange(70.0))
    with pytest.raises(FileExistsError, match="holds a run already"):
        Archive(tmp_path / "run", {}, clock=lambda: 0.0)


def test_the_view_draws_the_monitors_teeth_with_their_flute_numbers():
    """Once the monitors give teeth, the page's bars are theirs, not the view's tooth clock."""
    view = LiveView(50e-6, 7000.0, 2)
    t = np.arange(2000) * 50e-6
    view.append(t, np.sin(2 * np.pi * 233.3 * t), np.ones(t.shape[0], dtype=bool))
    own = view.tooth_peaks()
    assert len(own.peak) > 0
    np.testing.assert_array_equal(own.flute, own.tooth % 2)  # the view's own clock
    view.add_teeth(np.array([1, 0, 1]), np.array([5.0, 1.0, 6.0]))
    view.append(t + 0.1, np.sin(2 * np.pi * 233.3 * t), np.ones(t.shape[0], dtype=bool))
    teeth = view.tooth_peaks()
    np.testing.assert_array_equal(teeth.flute, [1, 0, 1])  # the clock's teeth are gone
    np.testing.assert_array_equal(teeth.peak, np.float32([5.0, 1.0, 6.0]))
    np.testing.assert_array_equal(teeth.tooth, [0, 1, 2])
