"""Tests of the monitors on synthetic force records with hand-computed features."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cutforce.monitoring import (
    DEFAULT_CONFIG,
    ChatterMonitor,
    MonitorEvent,
    MonitorInput,
    OverloadMonitor,
    PathTracker,
    ProcessInfo,
    TeachIn,
    ToolMonitor,
    ToothMonitor,
    WearTrend,
    check_spindle_speed,
    find_tooth_pass,
    monitor_estimate,
    monitor_input,
    read_events,
    write_events,
)
from cutforce.monitoring import chatter as chatter_module
from cutforce.monitoring.envelope import PartSummary
from cutforce.monitoring.path import HYSTERESIS, PathProfile
from cutforce.trace import Trace, TraceMeta

DT = 50e-6
SPEED = 6000.0  # min⁻¹: 200 Hz tooth pass with two flutes, 100 samples per tooth
FZ = 30e-6


def synthetic(
    seconds: float = 3.0,
    *,
    speed: float = SPEED,
    flutes: int = 2,
    amplitude=None,
    offset=None,
    noise: float = 0.3,
    seed: int = 0,
    extra=None,
) -> MonitorInput:
    """A cut: per tooth a sawtooth (rising over the tooth, dropping where the next flute
    starts), flute j scaled by ``amplitude(t)[j]`` on top of ``offset(t)[j]``, white noise.

    The table feeds ``f_z`` per tooth. ``extra(t)`` adds any further force.
    """
    t = np.arange(round(seconds / DT)) * DT
    f_tp = flutes * speed / 60.0
    phase = t * f_tp
    k = np.floor(phase).astype(int)
    frac = phase - k
    flute = k % flutes
    amp = np.ones((t.size, flutes)) if amplitude is None else np.asarray(amplitude(t))
    off = np.zeros((t.size, flutes)) if offset is None else np.asarray(offset(t))
    rows = np.arange(t.size)
    force = off[rows, flute] + amp[rows, flute] * 10.0 * (frac - 0.5)
    force += noise * np.random.default_rng(seed).standard_normal(t.size)
    if extra is not None:
        force += extra(t)
    position = 0.01 + FZ * phase
    return MonitorInput(t, force, np.ones(t.size, bool), position)


def run(data: MonitorInput, process: ProcessInfo | None = None, **kw) -> list[MonitorEvent]:
    mon = ToolMonitor(process or ProcessInfo(SPEED, 2), DT, **kw)
    mon.process(data)
    return list(mon.finish().events)


# -- events ------------------------------------------------------------------------------------


def test_events_round_trip_through_json_lines(tmp_path) -> None:
    events = [
        MonitorEvent(1.25, "breakage", "alarm", -7.5, -5.5, "flute 1 lost 90 %", 1.2531,
                     {"flute": 1, "unit": "noise levels"}),
        MonitorEvent(2.0, "chatter", "alarm", math.inf, 4.0, "chatter", 2.05, {"frequency": 1e3}),
    ]
    path = write_events(tmp_path / "events.jsonl", events)
    lines = path.read_text().splitlines()
    assert len(lines) == 2
    assert json.loads(lines[1])["value"] is None  # no NaN/inf in JSON
    back = read_events(path)
    assert back[0] == events[0]
    assert math.isnan(back[1].value)
    assert back[0].latency == pytest.approx(0.0031)
    with pytest.raises(ValueError, match="unknown event kind"):
        MonitorEvent(0, "explosion", "alarm", 0, 0, "", 0)  # type: ignore[arg-type]
    (tmp_path / "bad.jsonl").write_text('{"time": 1}\n')
    with pytest.raises(ValueError, match=r"bad\.jsonl: line 1"):
        read_events(tmp_path / "bad.jsonl")


# -- tooth features ----------------------------------------------------------------------------


def test_tooth_features_match_hand_computed_values() -> None:
    # flute 0 cuts 1.2, flute 1 0.8 of the sawtooth, offsets 2 and 3 N; 100 samples per
    # tooth in 16 angle bins: sample n is in bin floor(0.16 n)
    data = synthetic(2.0, amplitude=lambda t: np.tile([1.2, 0.8], (t.size, 1)),
                     offset=lambda t: np.tile([2.0, 3.0], (t.size, 1)), noise=0.0)  # fmt: skip
    teeth, _ = ToothMonitor(ProcessInfo(SPEED, 2), DT, DEFAULT_CONFIG).process(
        data.time, data.force, data.valid, data.table_position
    )
    n = np.arange(100)
    saw = 10.0 * (n / 100 - 0.5)
    bins = np.floor(n * 0.16).astype(int)
    bin_means = np.array([saw[bins == b].mean() for b in range(16)])
    late = teeth.start > 1.0
    for j, (a, c) in enumerate(((1.2, 2.0), (0.8, 3.0))):
        mine = late & (teeth.flute == j)
        np.testing.assert_allclose(teeth.mean[mine], c + a * bin_means.mean(), atol=1e-9)
        np.testing.assert_allclose(teeth.peak[mine], c + a * bin_means.max(), atol=1e-9)
        # the template is an EWMA (α = 1/16) of the earlier, alternating teeth; after a
        # tooth of amplitude b it stands at t_b = (b + (2 − b)(1 − α))/(2 − α) of the unit
        # tooth; this tooth (a) follows one of b = 2 − a, so its gain is a/t_b and its level
        # (gain·rms of the template) a·rms
        alpha = 1.0 / DEFAULT_CONFIG.template_teeth
        b = 2.0 - a
        t_b = (b + (2.0 - b) * (1.0 - alpha)) / (2.0 - alpha)
        np.testing.assert_allclose(teeth.gain[mine], a / t_b, rtol=1e-6)
        ac = bin_means - bin_means.mean()
        np.testing.assert_allclose(teeth.level[mine], a * np.sqrt(np.mean(ac**2)), rtol=1e-6)
        np.testing.assert_allclose(teeth.feed[mine], FZ, rtol=1e-9)
    assert np.all(teeth.flags[late] & 2)  # engaged


# -- breakage and chipping ---------------------------------------------------------------------


def broken_after(t_break: float, flute: int = 1):
    def amplitude(t):
        a = np.ones((t.size, 2))
        a[t >= t_break, flute] = 0.0
        a[t >= t_break, 1 - flute] = 1.1  # the next flute takes the double chip
        return a

    return amplitude


@pytest.mark.parametrize("t_break", [2.0, 2.0023, 2.0061])
def test_breakage_is_reported_within_a_revolution(t_break: float) -> None:
    events = run(synthetic(3.0, amplitude=broken_after(t_break), noise=1.0))
    kinds = [e.kind for e in events]
    assert kinds[0] == "breakage", events
    first = events[0]
    revolution = 60.0 / SPEED
    assert t_break - 0.5 * revolution <= first.time <= first.detected_at
    assert first.detected_at - t_break < revolution
    assert first.severity == "alarm"


def test_load_changes_common_to_all_teeth_raise_nothing() -> None:
    # depth doubles over 0.1 s (20 revolutions), then halves at once in a feed-steady cut;
    # an air gap from 2.5 s: all teeth change together, none alone
    def amplitude(t):
        a = 1.0 + np.clip((t - 1.0) / 0.1, 0.0, 1.0)
        a = np.where(t > 1.8, 1.0 + 0.9 * np.clip((1.9 - t) / 0.1, 0.0, 1.0) + 0.1, a)
        a = np.where(t > 2.5, a * np.clip((2.6 - t) / 0.1, 0.0, 1.0), a)
        return np.column_stack([a, a])

    assert run(synthetic(3.0, amplitude=amplitude, noise=1.0)) == []


def _falls_and_stays(t_drop: float, share: float):
    """Both flutes' load (mean and waveform) falls by ``share`` within one tooth period from
    ``t_drop``, then on by 1 % per revolution: a slot's exit, where the front of the
    engagement (the thickest chip) leaves the block first. In the study, exits took 10–15 %
    of the mean force within a tooth, and feed changes took 30–60 % of the estimate's mean
    force within two teeth."""
    tooth = 60.0 / SPEED / 2

    def level(t):
        a = 1.0 - share * np.clip((t - t_drop) / tooth, 0.0, 1.0)
        a -= 0.01 * np.clip((t - t_drop) / (2 * tooth), 0.0, None)
        return np.column_stack([a, a])

    return level


@pytest.mark.parametrize("share", [0.15, 0.3])
@pytest.mark.parametrize("t_drop", [2.0, 2.0023])
def test_a_load_that_falls_within_a_tooth_and_stays_down_is_no_breakage(t_drop, share) -> None:
    # the force integral's deficit against the revolutions before is as fast as a broken
    # flute's here; it is not confined to one window and does not come back up
    level = _falls_and_stays(t_drop, share)
    events = run(synthetic(2.6, amplitude=level, offset=lambda t: 10.0 * level(t), noise=1.0))
    assert [e for e in events if e.kind == "breakage"] == [], events


@pytest.mark.parametrize("t_break", [2.0, 2.0023, 2.0061])
def test_a_broken_flute_under_load_is_reported_within_a_revolution(t_break: float) -> None:
    # each flute's window also carries a mean force (10 N) that the broken flute loses
    amp = broken_after(t_break)
    events = run(synthetic(2.6, amplitude=amp, offset=lambda t: 10.0 * amp(t), noise=1.0))
    assert events, "no event"
    assert events[0].kind == "breakage", events
    assert t_break - 0.5 * 60.0 / SPEED <= events[0].time <= events[0].detected_at
    assert events[0].detected_at - t_break < 60.0 / SPEED


def test_chipping_names_the_flute_that_cuts_less() -> None:
    def amplitude(t):
        a = np.ones((t.size, 2))
        a[t >= 1.5, 0] = 0.8  # flute 0 chipped: it cuts less ...
        a[t >= 1.5, 1] = 1.2  # ... and flute 1 removes what it left
        return a

    events = run(synthetic(3.0, amplitude=amplitude, noise=1.0))
    chips = [e for e in events if e.kind == "chipping"]
    assert chips, events
    assert chips[0].data["flute"] == 0
    assert 1.5 - 0.05 <= chips[0].time <= chips[0].detected_at < 1.5 + 0.3
    assert "breakage" not in [e.kind for e in events]


def _load_step(ratio: float, t_step: float, chip_at: float | None = None):
    """Three flutes; the load goes to ``ratio`` within one revolution from ``t_step``, and
    during that revolution flute 0 takes a 15 % smaller share (a depth step on the stage
    family: the estimate's waveform changes before the template follows). From ``chip_at``
    flute 0 is chipped: it cuts 20 % less and flute 1, the next to cut, 20 % more."""
    rev = 60.0 / SPEED

    def amplitude(t):
        x = np.clip((t - t_step) / rev, 0.0, 1.0)[:, None]
        during = ((t >= t_step) & (t < t_step + rev))[:, None]
        shares = np.where(during, [[0.85, 1.075, 1.075]], 1.0)
        if chip_at is not None:
            shares = np.where((t >= chip_at)[:, None], [[0.8, 1.2, 1.0]], shares)
        return (1.0 + (ratio - 1.0) * x) * shares

    return amplitude


@pytest.mark.parametrize("ratio", [1.2, 1.3])
def test_a_load_step_that_moves_the_flute_shares_is_no_chipping(ratio: float) -> None:
    # the template's RMS follows the step revolutions late; the revolution's mean gain
    # (its cut against the template) does not, and a chip leaves it where it was
    amp = _load_step(ratio, 1.5)
    data = synthetic(3.0, flutes=3, amplitude=amp, offset=lambda t: 5.0 * amp(t), noise=0.3)
    assert run(data, ProcessInfo(SPEED, 3)) == []


def test_a_chip_after_a_load_step_is_still_found() -> None:
    amp = _load_step(1.3, 1.0, chip_at=2.0)
    data = synthetic(3.0, flutes=3, amplitude=amp, offset=lambda t: 5.0 * amp(t), noise=0.3)
    events = run(data, ProcessInfo(SPEED, 3))
    assert events, "no event"
    assert events[0].kind == "chipping", events  # the first: nothing at the step
    assert events[0].data["flute"] == 0
    assert 2.0 - 0.05 <= events[0].time <= events[0].detected_at < 2.0 + 0.1


def test_no_tooth_alarm_on_a_steady_cut_with_runout() -> None:
    runout = lambda t: np.tile([1.15, 0.85], (t.size, 1))  # noqa: E731
    assert run(synthetic(4.0, amplitude=runout, noise=1.5, seed=3)) == []


# -- chatter -----------------------------------------------------------------------------------


def test_chatter_reported_at_its_frequency_and_not_for_periodic_content() -> None:
    onset, f_chatter = 1.5, 1234.5

    def growing(t):
        envelope = np.clip((t - onset) / 0.05, 0.0, 1.0)
        return 8.0 * envelope * np.sin(2 * np.pi * f_chatter * t)

    events = run(synthetic(2.5, extra=growing, noise=2.0))
    chatter = [e for e in events if e.kind == "chatter"]
    assert len(chatter) == 1, events
    assert chatter[0].data["frequency"] == pytest.approx(f_chatter, rel=0.005)
    assert onset <= chatter[0].time
    assert chatter[0].detected_at - onset < 0.1
    # a strong tone at a spindle harmonic (runout, forced vibration) is no chatter
    harmonic = lambda t: 8.0 * np.sin(2 * np.pi * 7 * SPEED / 60 * t)  # noqa: E731
    assert [e for e in run(synthetic(2.5, extra=harmonic, noise=2.0)) if e.kind == "chatter"] == []


def test_chatter_from_the_first_hops_is_not_learned_as_stable() -> None:
    # the cut chatters 70 ms into the record: the first ten hops are no stable level
    onset = 0.07
    growing = lambda t: 8.0 * np.clip((t - onset) / 0.05, 0.0, 1.0) * np.sin(  # noqa: E731
        2 * np.pi * 1234.5 * t)
    chatter = [e for e in run(synthetic(0.6, extra=growing, noise=2.0)) if e.kind == "chatter"]
    assert len(chatter) == 1, chatter
    assert onset <= chatter[0].time
    assert chatter[0].detected_at - onset < 0.1


def test_chatter_is_seen_through_short_invalid_stretches_at_every_tooth(monkeypatch) -> None:
    # a heavy cut at low feed: the table stops or reverses at every tooth and the estimate
    # is invalid (uncompensated friction, 60 N off) for 2 ms of each 20 ms tooth period
    speed, onset = 1500.0, 1.0
    growing = lambda t: 8.0 * np.clip((t - onset) / 0.05, 0.0, 1.0) * np.sin(  # noqa: E731
        2 * np.pi * 1234.5 * t)
    data = synthetic(2.0, speed=speed, extra=growing, noise=2.0)
    gaps = (data.time * 2 * speed / 60.0) % 1.0 < 0.1
    data = MonitorInput(data.time, np.where(gaps, data.force + 60.0, data.force), ~gaps,
                        data.table_position)
    process = ProcessInfo(speed, 2)
    chatter = [e for e in run(data, process) if e.kind == "chatter"]
    assert len(chatter) >= 1
    assert onset <= chatter[0].time
    assert chatter[0].detected_at - onset < 0.1
    assert chatter[0].data["frequency"] == pytest.approx(1234.5, rel=0.01)
    # every gap starting the comb over (a revolution of history lost each time): none
    monkeypatch.setattr(chatter_module, "BRIDGE", 0.0)
    assert [e for e in run(data, process) if e.kind == "chatter"] == []


def test_a_cuts_growing_load_is_no_chatter() -> None:
    # an entry: the tooth-pass force grows from 0 to 20 N within 0.1 s; its leak through
    # the comb sits at the harmonics, and the skirt just outside their guard passes the
    # spectral test, but the force repeats every revolution (once-per-revolution 0.06)
    entry = lambda t: np.column_stack([20.0 / (1.0 + np.exp(-(t - 0.2) / 0.02))] * 2)  # noqa: E731
    data = synthetic(0.6, amplitude=entry, noise=0.2)
    assert [e for e in run(data) if e.kind == "chatter"] == []
    ungated = dataclasses.replace(DEFAULT_CONFIG, chatter_opr=0.0)
    assert [e.kind for e in run(data, config=ungated)] == ["chatter"]


@pytest.mark.parametrize(("ramp", "noise"), [(0.03, 0.2), (0.05, 0.2), (0.1, 0.05)])
def test_a_cut_that_fades_out_over_revolutions_is_no_chatter(ramp: float, noise: float) -> None:
    # an exit: the tooth-pass force falls linearly to nothing over 3-10 revolutions. A
    # single comb passes the fall per revolution times the waveform, next to the tooth pass,
    # and once little force is left that passes the spectral and once-per-revolution tests
    # (a chatter alarm at 205-218 Hz); the double comb cancels a load that changes by the
    # same amount every revolution
    def fade(t):
        a = 2.0 * np.clip((0.4 - t) / ramp, 0.0, 1.0)
        return np.column_stack([a, a])

    events = run(synthetic(0.6, amplitude=fade, noise=noise))
    assert [e for e in events if e.kind == "chatter"] == []


def test_a_ring_that_dies_away_is_no_chatter(monkeypatch) -> None:
    # an impact at 0.3 s rings a 1500 Hz mode down with a 20 ms time constant: narrow-band,
    # not periodic, but its energy halves from one 10 ms hop to the next
    ring = lambda t: 60.0 * np.exp(-np.clip(t - 0.3, 0.0, None) / 0.02) * (t >= 0.3) * np.sin(  # noqa: E731
        2 * np.pi * 1500.0 * t)
    data = synthetic(0.8, extra=ring, noise=2.0)
    assert [e for e in run(data) if e.kind == "chatter"] == []
    monkeypatch.setattr(chatter_module, "DECAY", 0.0)
    assert len([e for e in run(data) if e.kind == "chatter"]) == 1


def test_chatter_monitor_once_per_revolution_indicator() -> None:
    data = synthetic(2.0, noise=0.5, extra=lambda t: 5 * np.sin(2 * np.pi * 1234.5 * t) * (t > 1))
    mon = ChatterMonitor(ProcessInfo(SPEED, 2), DT, DEFAULT_CONFIG)
    (event, _), = mon.process(data.time, data.force, data.valid)
    # stable: the force repeats every revolution; chattering: half its variance does not
    assert event.data["once_per_revolution_stable"] < 0.05
    assert event.data["once_per_revolution"] > 0.1


# -- overload, path ----------------------------------------------------------------------------


def test_overload_once_per_excursion_at_the_moving_average() -> None:
    t = np.arange(40000) * DT
    force = np.where((t > 0.5) & (t < 0.8), 120.0, 10.0) + 50.0 * (np.arange(t.size) % 2 - 0.5)
    force[(t > 1.2) & (t < 1.21)] = 150.0  # 10 ms: the mean over 1 ms exceeds
    mon = OverloadMonitor(100.0, 1e-3, DT)
    events = mon.process(t, force, np.ones(t.size, bool))
    assert [round(e.time, 3) for e in events] == [0.5, 1.2]
    # the value at the crossing: above the limit, below the step (the ±25 N dither averages out)
    assert 100.0 < events[0].value < 110.0
    assert events[0].detected_at - events[0].time == pytest.approx(0.5e-3 - 0.5 * DT)


def test_overload_allows_for_the_friction_margin_where_the_direction_is_in_doubt() -> None:
    # a stop: for 5 ms the wrong direction's friction (2 F_c = 110 N) is in the estimate,
    # and the observer says so with its margin; later a real overload during a doubt
    t = np.arange(20000) * DT
    force = np.full(t.size, 10.0)
    margin = np.zeros(t.size)
    leak = (t >= 0.3) & (t < 0.305)
    force[leak], margin[leak] = 110.0, 110.0
    crash = (t >= 0.7) & (t < 0.71)
    force[crash], margin[crash] = 300.0, 110.0
    valid = np.ones(t.size, bool)
    blind = OverloadMonitor(100.0, 1e-3, DT).process(t, force, valid)
    assert [round(e.time, 3) for e in blind] == [0.3, 0.7]  # without the margin: both
    events = OverloadMonitor(100.0, 1e-3, DT).process(t, force, valid, margin)
    assert [round(e.time, 3) for e in events] == [0.7]  # the leak is what 2 F_c explains
    (crash_event,) = events
    # the first window whose mean less its mean margin passes 100 N: 11 of 20 crash samples
    assert crash_event.threshold == pytest.approx(100.0 + 11 / 20 * 110.0)
    assert crash_event.data["friction_margin"] == pytest.approx(11 / 20 * 110.0)
    assert crash_event.value == pytest.approx((11 * 300.0 + 9 * 10.0) / 20)
    assert "friction margin" in crash_event.detail
    # chunk-exact like every monitor, and a zero margin changes nothing
    mon = OverloadMonitor(100.0, 1e-3, DT)
    chunked = [e for a in range(0, t.size, 333)
               for e in mon.process(t[a:a + 333], force[a:a + 333], valid[a:a + 333],
                                    margin[a:a + 333])]  # fmt: skip
    assert chunked == events
    zero = OverloadMonitor(100.0, 1e-3, DT).process(t, force, valid, np.zeros(t.size))
    assert [(e.time, e.value, e.threshold) for e in zero] == [
        (e.time, e.value, e.threshold) for e in blind]  # fmt: skip


def test_monitor_input_refuses_a_negative_or_missing_margin() -> None:
    t = np.arange(10) * DT
    for bad in (-1.0, np.nan):
        margin = np.zeros(10)
        margin[4] = bad
        with pytest.raises(ValueError, match=r"friction_margin.*sample 4"):
            MonitorInput(t, np.zeros(10), np.ones(10, bool), t, margin)
    np.testing.assert_array_equal(MonitorInput(t, t, t > 0, t).friction_margin, 0.0)


def test_path_ignores_dither_and_finds_reversals() -> None:
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(0.01, 0.02, 5000), np.linspace(0.02, 0.015, 2500)])
    x = x + 1e-6 * rng.standard_normal(x.size)  # noise: a fifth of the dead band
    x = np.concatenate([x, np.full(3000, x[-1]) + 1e-6 * rng.standard_normal(3000)])
    tracker = PathTracker()
    s = np.concatenate([tracker.process(part) for part in np.array_split(x, 7)])
    profile = tracker.profile()
    # the follower lags by its dead band: one band lost at the start, two at the reversal
    assert profile.length == pytest.approx(0.015 - 3 * HYSTERESIS, abs=5e-6)
    assert profile.reversals == pytest.approx((0.02,), abs=10e-6)
    assert s[-1] == pytest.approx(profile.length)
    assert np.all(np.diff(s) >= 0)


# -- teach-in, air cut, wear ---------------------------------------------------------------------


def part(amplitude=None, seed: int = 0, seconds: float = 3.0) -> MonitorInput:
    return synthetic(seconds, amplitude=amplitude, noise=1.0, seed=seed)


def summary(data: MonitorInput) -> PartSummary:
    return monitor_estimate(data, ProcessInfo(SPEED, 2), sample_period=DT).part


def test_teach_in_bands_tighten_with_more_parts_and_air_cut_is_found() -> None:
    goods = [summary(part(seed=k)) for k in range(5)]
    one, five = TeachIn(goods[:1], DEFAULT_CONFIG), TeachIn(goods, DEFAULT_CONFIG)
    width = lambda ref: np.nanmedian(np.diff(np.array(ref.band()), axis=0))  # noqa: E731
    assert width(five) < 0.7 * width(one)
    # the tool is missing from 1.5 s on: no force where the reference cut
    missing = part(lambda t: np.where((t > 1.5)[:, None], 0.0, np.ones((t.size, 2))), seed=9)
    result = monitor_estimate(missing, ProcessInfo(SPEED, 2), sample_period=DT, reference=five)
    air = [e for e in result.events if e.kind == "air_cut"]
    assert air
    assert 1.5 <= air[0].time < 1.6
    # a good part against the same reference: nothing
    quiet = monitor_estimate(part(seed=11), ProcessInfo(SPEED, 2), sample_period=DT,
                             reference=five)  # fmt: skip
    assert quiet.events == ()


def test_no_air_cut_where_good_parts_scatter_as_much_as_the_cut() -> None:
    # the cut's level varies from one 20 ms stretch to the next by a factor e^±1: a bin of
    # a good part falls below 0.3·μ about as often as it would without the tool
    def varying(seed):
        gain = np.random.default_rng(100 + seed).lognormal(0.0, 1.0, 200)
        return lambda t: np.repeat(gain[np.floor(t / 0.02).astype(int), None], 2, axis=1)

    ref = TeachIn([summary(part(varying(k), seed=k)) for k in range(5)], DEFAULT_CONFIG)
    lo, _ = ref.band()
    assert np.nanmedian(lo[ref.cutting]) < 0  # the band cannot tell a cut from none
    air = [e for s in range(20, 26) for e in monitor_estimate(
        part(varying(s), seed=s), ProcessInfo(SPEED, 2), sample_period=DT, reference=ref
    ).events if e.kind == "air_cut"]  # fmt: skip
    assert air == []  # 2 on these six parts when a level below 0.3·μ was enough


def test_envelope_and_wear_trend_for_parts_that_cut_harder() -> None:
    ref = TeachIn([summary(part(seed=k)) for k in range(3)], DEFAULT_CONFIG)
    wear = WearTrend(ref, DEFAULT_CONFIG)
    drifts = []
    for k, rise in enumerate((0.0, 0.1, 0.25, 0.4)):
        data = part(lambda t, r=rise: np.full((t.size, 2), 1.0 + r), seed=20 + k)
        result = monitor_estimate(data, ProcessInfo(SPEED, 2), sample_period=DT,
                                  reference=ref, wear=wear)  # fmt: skip
        drifts.append([e for e in result.events if e.kind == "wear"])
        if rise >= 0.25:
            assert [e for e in result.events if e.kind == "envelope"]
    assert drifts[0] == []
    assert drifts[1] == []
    assert drifts[3][0].value == pytest.approx(0.4, abs=0.05)
    assert drifts[3][0].data["projected_part"] == pytest.approx(5.0, abs=1.0)  # +50 % limit
    assert wear.ratios[0] == pytest.approx(1.0, abs=0.03)


def test_reference_from_another_program_is_refused() -> None:
    ref = TeachIn([summary(part())], DEFAULT_CONFIG)
    shifted = part()
    other = MonitorInput(shifted.time, shifted.force, shifted.valid, shifted.table_position + 2e-3)
    with pytest.raises(ValueError, match=r"another program: it starts at 12\.000 mm"):
        monitor_estimate(other, ProcessInfo(SPEED, 2), sample_period=DT, reference=ref)
    with pytest.raises(ValueError, match="spindle speed 7000 min"):
        monitor_estimate(part(), ProcessInfo(7000.0, 2), sample_period=DT, reference=ref)
    longer = PathProfile(0.01, 0.02, 0.01, ())
    assert any("long" in r for r in ref.first.profile.differences(longer))
    with pytest.raises(ValueError, match="not of the same program"):
        TeachIn([summary(part()), summary(part(seconds=2.0))], DEFAULT_CONFIG)


# -- spindle speed -----------------------------------------------------------------------------


def test_spindle_speed_off_by_more_than_two_percent_warns_naming_both() -> None:
    data = synthetic(2.0, amplitude=lambda t: np.tile([1.1, 0.9], (t.size, 1)))
    found = find_tooth_pass(data.force, data.valid, DT, flutes=2)
    assert found.tooth_pass_frequency == pytest.approx(200.0, rel=1e-4)
    assert found.spindle_speed == pytest.approx(SPEED, rel=1e-4)
    assert find_tooth_pass(data.force, data.valid, DT).flutes == 2  # from the runout line
    assert check_spindle_speed(data.force, data.valid, DT, ProcessInfo(6100, 2)).warning is None
    warning = check_spindle_speed(data.force, data.valid, DT, ProcessInfo(6300, 2)).warning
    assert "6300 min^-1" in warning
    assert "6000 min^-1" in warning
    result = monitor_estimate(data, ProcessInfo(6300, 2), sample_period=DT)
    assert any("disagrees" in w for w in result.warnings)


@pytest.mark.parametrize(("cut", "given", "warns"), [(2, 2, False), (2, 4, True), (3, 2, True),
                                                     (3, 3, False), (4, 2, True)])
def test_a_flute_count_the_force_contradicts_warns(cut: int, given: int, warns: bool) -> None:
    # a cut with ``cut`` flutes and runout, monitored as a tool of ``given`` flutes at the
    # right speed
    data = synthetic(2.0, flutes=cut, amplitude=lambda t: np.tile(
        1.0 + 0.1 * np.cos(2 * np.pi * np.arange(cut) / cut), (t.size, 1)))
    result = monitor_estimate(data, ProcessInfo(SPEED, given), sample_period=DT)
    flutes = [w for w in result.warnings if "check --flutes" in w]
    assert bool(flutes) == warns, result.warnings
    if warns:  # the line named is a spindle harmonic that is no harmonic of the given teeth
        k = int(flutes[0].split(" Hz, ")[1].split("x the spindle frequency")[0])
        assert k % given != 0
        assert f"{k * SPEED / 60.0:.1f} Hz" in flutes[0]


# -- streaming ---------------------------------------------------------------------------------


BREAK_AND_CHATTER = synthetic(
    2.5,
    amplitude=broken_after(2.2),
    extra=lambda t: 6.0 * np.clip((t - 1.4) / 0.05, 0, 1) * np.sin(2 * np.pi * 987.0 * t),
    noise=1.0,
)


@settings(max_examples=15, deadline=None)
@given(st.lists(st.integers(min_value=1, max_value=7000), min_size=1, max_size=30))
def test_any_chunking_gives_the_same_events_bit_for_bit(cuts: list[int]) -> None:
    data = BREAK_AND_CHATTER
    process = ProcessInfo(SPEED, 2, force_limit=4.3)

    def events(bounds):
        mon = ToolMonitor(process, DT, delay=7.5e-4)
        for a, b in itertools.pairwise(bounds):
            mon.process(data.slice(a, b))
        result = mon.finish()
        return result.events, result.teeth

    whole = events([0, len(data)])
    bounds = [0, *sorted({min(c * 7, len(data)) for c in cuts}), len(data)]
    chunked = events(sorted(set(bounds)))
    assert chunked[0] == whole[0]
    assert {e.kind for e in whole[0]} >= {"breakage", "chatter", "overload"}
    for name in ("start", "gain", "residual", "level", "flags"):
        np.testing.assert_array_equal(getattr(chunked[1], name), getattr(whole[1], name))


def test_monitor_input_reads_only_the_logged_table_position() -> None:
    n = 400
    meta = TraceMeta(sample_period=DT)
    trace = Trace(np.arange(n) * DT, np.zeros(n), np.zeros(n), np.linspace(0, 1e-3, n), meta,
                  force_true=np.full(n, 1e9))  # fmt: skip

    class Estimate:  # the parts of a ForceEstimate that monitor_input uses
        time = trace.time - 2 * DT
        force = np.ones(n)
        valid = np.ones(n, bool)
        delay_samples = 2
        friction_margin = np.full(n, 3.0)

        def __len__(self) -> int:
            return n

    data = monitor_input(trace, Estimate())  # type: ignore[arg-type]
    np.testing.assert_array_equal(data.force[2:], 1.0)  # the estimate, never force_true
    assert not data.valid[:2].any()  # no position known yet
    np.testing.assert_array_equal(data.table_position[2:], trace.table_position[:-2])
    np.testing.assert_array_equal(data.friction_margin, 3.0)  # the estimate's, unshifted


def test_a_saved_teach_in_loads_with_the_same_band_and_refuses_other_bins(tmp_path) -> None:
    rng = np.random.default_rng(3)
    profile = PathProfile(0.01, 0.06, 0.05, (0.04,))
    base = np.r_[np.full(20, 0.2), np.full(160, 10.0), np.full(20, 0.2)]
    parts = [PartSummary(7000.0, 2, DEFAULT_CONFIG.path_bin, DEFAULT_CONFIG.bins_per_tooth,
                         profile, np.where(np.arange(200) == 5, np.nan,
                                           base * (1 + 0.03 * rng.standard_normal(200))))
             for _ in range(3)]  # fmt: skip
    ref = TeachIn(parts, DEFAULT_CONFIG)
    loaded = TeachIn.load(ref.save(tmp_path / "ref.json"), DEFAULT_CONFIG)
    for a, b in zip(ref.band(), loaded.band(), strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(ref.cutting, loaded.cutting)
    assert (loaded.parts, loaded.first.profile) == (3, profile)
    coarse = dataclasses.replace(DEFAULT_CONFIG, path_bin=0.5e-3)
    with pytest.raises(ValueError, match=r"ref\.json: taught with path bins of 0\.25 mm"):
        TeachIn.load(tmp_path / "ref.json", coarse)


def _ringing(seconds: float = 3.0, seed: int = 0, chatter=None) -> MonitorInput:
    """A good part whose program rings a mode of the axis at the same place every time.

    From 1.40 to 1.55 s (the same stretch of path in every part: the table feeds with the
    teeth) a 1650 Hz tone of 3 N (halfway between spindle harmonics), what the estimate of
    family-0-0 shows where its cut enters (at 1.6 kHz); ``chatter(t)`` adds any further
    force.
    """

    def extra(t):
        ring = 3.0 * np.clip(np.minimum(t - 1.40, 1.55 - t) / 0.02, 0.0, 1.0)
        out = ring * np.sin(2 * np.pi * 1650.0 * t)
        return out if chatter is None else out + chatter(t)

    return synthetic(seconds, noise=1.0, seed=seed, extra=extra)


def test_good_parts_teach_where_the_program_rings_the_axis_and_chatter_is_still_found(
    tmp_path,
) -> None:
    process = ProcessInfo(SPEED, 2)

    def chatter_alarms(data, reference=None):
        result = monitor_estimate(data, process, sample_period=DT, reference=reference)
        return [e for e in result.events if e.kind == "chatter"], result.part

    # a first part cannot tell the ring from chatter
    first, _ = chatter_alarms(_ringing(seed=1))
    assert len(first) == 1
    assert 1.40 <= first[0].time < 1.45
    assert first[0].data["frequency"] == pytest.approx(1650.0, rel=0.005)
    goods = [chatter_alarms(_ringing(seed=k))[1] for k in range(2, 5)]
    assert all(np.max(g.chatter) > 0 for g in goods)
    ref = TeachIn(goods, DEFAULT_CONFIG)
    # the same ring against the reference: the good parts had it there
    assert chatter_alarms(_ringing(seed=7), ref)[0] == []
    # chatter elsewhere, and chatter growing far beyond the ring at the same place, are found
    for onset in (2.2, 1.45):
        grow = lambda t, t0=onset: (  # noqa: E731
            30.0 * np.clip((t - t0) / 0.05, 0.0, 1.0) * np.sin(2 * np.pi * 1234.5 * t))
        found, _ = chatter_alarms(_ringing(seed=8, chatter=grow), ref)
        assert len(found) == 1, onset
        assert onset <= found[0].time
        assert found[0].detected_at - onset < 0.1
        assert found[0].data["frequency"] == pytest.approx(1234.5, rel=0.005)
    # the taught energies survive the reference file; one written before them has none
    path = ref.save(tmp_path / "ref.json")
    np.testing.assert_array_equal(TeachIn.load(path, DEFAULT_CONFIG).chatter_limit(),
                                  ref.chatter_limit())  # fmt: skip
    old = json.loads(path.read_text())
    del old["chatter"]
    (tmp_path / "old.json").write_text(json.dumps(old))
    assert TeachIn.load(tmp_path / "old.json", DEFAULT_CONFIG).chatter_limit() is None


def test_a_reference_whose_chatter_alarm_the_other_good_parts_share_is_taught() -> None:
    from cutforce.cli.monitor import _Done, _teach

    def done(name, data):
        result = monitor_estimate(data, ProcessInfo(SPEED, 2), sample_period=DT)
        return _Done(name, "reference", result, 3.0, ())

    rings = [done(f"good{k}", _ringing(seed=k)) for k in range(3)]
    assert all([e.kind for e in d.result.events] == ["chatter"] for d in rings)
    notes: list[str] = []
    taught = _teach(rings, [Path(d.name) for d in rings], notes)
    assert taught.parts == 3
    assert len(notes) == 3
    assert "good0: chatter alarm at 1.4" in notes[0]
    assert "taught as the program's own" in notes[0]
    with pytest.raises(ValueError, match=r"good0: not a good part to teach: chatter alarm .*one"
                       r" good part alone"):  # fmt: skip
        _teach(rings[:1], [Path("good0")], [])
    grow = lambda t: 30.0 * np.clip((t - 2.2) / 0.05, 0, 1) * np.sin(  # noqa: E731
        2 * np.pi * 1234.5 * t)
    chattered = done("bad", _ringing(seed=5, chatter=grow))
    with pytest.raises(ValueError, match=r"bad: not a good part to teach: chatter alarm at 2\.2"
                       r".*no other good part rang as much there"):  # fmt: skip
        _teach([*rings, chattered], [Path("x")], [])


def _one_tooth_dips(times: list[float], flute: int = 1, left: float = 0.3):
    """Flute ``flute`` cuts only ``left`` of its chip on one tooth at each time, then recovers
    (an excursion of the estimate that looks like a breakage for one tooth)."""
    tooth = 60.0 / SPEED / 2

    def amplitude(t):
        a = np.ones((t.size, 2))
        for t0 in times:
            # the tooth of ``flute`` that starts at or after t0
            k = math.ceil(t0 / tooth)
            k += (k - flute) % 2
            a[(t >= k * tooth) & (t < (k + 1) * tooth), flute] = left
        return a

    return amplitude


def test_a_dip_while_the_load_falls_slowly_is_not_a_breakage() -> None:
    # a slot's exit: the load falls by about 1 % per revolution (under the 4-revolution load
    # gate's 10 %) while the estimate loses 70 % of one flute's cut for two revolutions (the
    # study's one false alarm on paper2016, 0.14 s before the tool left the block, looked
    # like this); the load 16 revolutions back is 30 % higher, so breakage is not judged
    revolution = 60.0 / SPEED
    tooth = revolution / 2
    t_fall, rate, t_dip = 2.0, 0.012, 2.3

    def amplitude(t):
        level = np.clip(1.0 - rate * (t - t_fall) / revolution, 0.3, 1.0)
        a = np.repeat(level[:, None], 2, axis=1)
        k = math.ceil(t_dip / tooth)
        k += (k - 1) % 2  # a tooth of flute 1, and its next one
        for kk in (k, k + 2):
            a[(t >= kk * tooth) & (t < (kk + 1) * tooth), 1] *= 0.3
        return a

    mon = ToolMonitor(ProcessInfo(SPEED, 2), DT, keep_teeth=True)
    mon.process(synthetic(2.6, amplitude=amplitude, noise=1.5, seed=3))
    result = mon.finish()
    teeth = result.teeth
    near = (teeth.start > t_dip - tooth) & (teeth.start < t_dip + 3 * tooth) & (teeth.flute == 1)
    assert np.any(teeth.z[near] < -DEFAULT_CONFIG.breakage_sigma)  # it looks like a breakage
    assert [e for e in result.events if e.kind == "breakage"] == []
    # the same two revolutions in steady cutting are one (the flute's next tooth confirms)
    steady = run(synthetic(2.6, amplitude=lambda t: amplitude(t) / np.clip(
        1.0 - rate * (t - t_fall) / revolution, 0.3, 1.0)[:, None], noise=1.5, seed=3))
    assert [e.kind for e in steady][:1] == ["breakage"], steady


def test_a_flute_that_recovers_on_its_next_tooth_is_not_broken() -> None:
    # one-tooth losses of 70 % at 5.5-8 noise levels: the single-tooth statistic passes the
    # breakage threshold, but the flute cuts again a revolution later; a broken flute would
    # not (the decision waits for the flute's next tooth, issue 12's false alarms)
    dips = [1.5, 1.9, 2.3, 2.7, 3.1, 3.5]
    mon = ToolMonitor(ProcessInfo(SPEED, 2), DT, keep_teeth=True)
    mon.process(synthetic(4.0, amplitude=_one_tooth_dips(dips), noise=2.2, seed=5))
    result = mon.finish()
    teeth = result.teeth
    armed = (teeth.flags & 4) > 0
    passed = armed & (teeth.z < -DEFAULT_CONFIG.breakage_sigma) & (teeth.flute == 1)
    assert passed.sum() >= 3  # the statistic did cross the threshold on those teeth
    assert [e for e in result.events if e.kind == "breakage"] == []
    # the same loss, kept: found on the flute's next tooth, within about two revolutions
    t_break = 2.0
    revolution = 60.0 / SPEED

    def kept(t):
        a = np.ones((t.size, 2))
        a[t >= t_break, 1] = 0.3
        return a

    events = run(synthetic(4.0, amplitude=kept, noise=2.2, seed=5))
    assert events, events
    assert events[0].kind == "breakage", events
    assert events[0].data["flute"] == 1
    assert events[0].detected_at - t_break < 2.2 * revolution
