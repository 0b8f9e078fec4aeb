"""Friction map from synthetic idling runs with a known position-dependent friction."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from synthetic_bench import (
    BenchPlant,
    FrictionCurve,
    Reference,
    back_and_forth,
    simulate_bench,
)

from cutforce.estimation import EstimatorDesign, EstimatorSettings, build_friction_map
from cutforce.friction import FrictionMap, FrictionProvenance, load_friction, save_friction
from cutforce.friction.files import METADATA_KEY
from cutforce.models import Element, MultiMassChain, Spring
from cutforce.observers import make_observer
from cutforce.observers._kernel import SLOW
from cutforce.stage import StageParameters

JR, MT, KR, LEAD, KT = 7.1e-5, 25.0, 1.0e8, 0.005, 0.64
DT = 50e-6
FINE = 5
BIN = 100e-6
SIGMA = 2.0  # per-run, per-bin friction scatter [N]
WARMUP_DROP = 8.0  # runs 1-2 have lower friction [N]
CHAIN = MultiMassChain((Element("rotary", JR), Element("translational", MT)),
                       (Spring(KR, 2700.0),), LEAD)
PLANT = BenchPlant(CHAIN, KT, omega_cc=4000.0, omega_comp=6000.0, motor_dead_time=0.7e-3,
                   table_dead_time=0.3e-3, friction_motor_share=0.3)
STAGE = StageParameters(torque_constant=KT, screw_lead=LEAD, motor_inertia=JR, table_mass=MT,
                        omega_cc=4000.0, omega_comp=6000.0, motor_dead_time=0.7e-3,
                        table_dead_time=0.3e-3, source="bench truth")
GRID = np.arange(-0.002, 0.014, 1e-6)  # 1 µm friction grid of the bench
BIN_OF_GRID = np.floor(GRID / BIN + 1e-9).astype(int)
N_GRID_BINS = BIN_OF_GRID.max() - BIN_OF_GRID.min() + 1


def true_positive(x):
    return 40.0 + 5.0 * np.sin(2 * np.pi * x / LEAD) + 200.0 * x  # lead ripple + trend


def true_negative(x):
    return -(35.0 + 4.0 * np.sin(2 * np.pi * x / LEAD + 1.0))


REFERENCE = back_and_forth(DT, 0.0, 0.010, 0.02, 0.5)


def from_runs(traces, discard, bin_width=BIN, **observer_options):
    """The friction map of MEDOB with lag compensation (the defaults) from idling runs."""
    settings = EstimatorSettings(design=EstimatorDesign(bin_width=bin_width))
    return build_friction_map(traces, STAGE, settings, discard=discard, **observer_options)


def idle_run(noise=None, drop=0.0, run=None, reference=REFERENCE, plant=PLANT):
    pos, neg = true_positive(GRID) - drop, true_negative(GRID) + drop
    if noise is not None:
        pos = pos + noise[0][BIN_OF_GRID - BIN_OF_GRID.min()]
        neg = neg + noise[1][BIN_OF_GRID - BIN_OF_GRID.min()]
    curve = FrictionCurve(GRID[0], 1e-6, pos, neg)
    return simulate_bench(plant, DT, reference.position.size, fine_steps=FINE,
                          reference=reference, friction=curve, run=run).trace


@pytest.fixture(scope="module")
def clean_run():
    return idle_run(run=1)


@pytest.fixture(scope="module")
def noisy_runs():
    rng = np.random.default_rng(2016)
    noises = [rng.normal(0.0, SIGMA, size=(2, N_GRID_BINS)) for _ in range(5)]
    drops = [WARMUP_DROP, WARMUP_DROP, 0.0, 0.0, 0.0]
    traces = [idle_run(nz, d, run=i + 1) for i, (nz, d) in enumerate(zip(noises, drops,
                                                                           strict=True))]
    return traces, noises, drops


def added(noises, drops, fmap, run):
    """The perturbation of one run on the map's bins: shape (2, n_bins)."""
    idx = np.floor(fmap.bin_centres / BIN).astype(int) - BIN_OF_GRID.min()
    return np.stack([noises[run][0][idx] - drops[run], noises[run][1][idx] + drops[run]])


def test_recovers_a_known_position_dependent_friction(clean_run):
    fmap = from_runs([clean_run], 0)
    c = fmap.bin_centres
    for curve, truth in ((fmap.positive, true_positive), (fmap.negative, true_negative)):
        ok = np.flatnonzero(np.isfinite(curve))
        assert ok.size > 80  # about 9.5 mm of the 10 mm stroke at full feed
        err = curve[ok] - truth(c[ok])
        assert np.max(np.abs(err[1:-1])) < 0.05
        assert np.max(np.abs(err)) < 0.5  # partly filled edge bins
    assert fmap.min_speed == pytest.approx(0.25 * 0.02)  # applied down to a quarter of feed
    assert fmap.cover_speed == pytest.approx(0.8 * 0.02)  # feed motion must be covered
    assert fmap.coverage(1)[0] < 0.0006
    assert fmap.coverage(1)[1] > 0.0094


def two_feeds(fast: float = 0.02, slow: float = 0.01, acceleration: float = 0.5) -> Reference:
    """0 → 10 mm at ``fast`` up to 5 mm and at ``slow`` after (a feed override), back at ``fast``.

    The forward stroke as the simulator's planner makes it: towards the segment's feed,
    acceleration-limited, braking to stop at 10 mm.
    """
    v, x, speeds = 0.0, 0.0, [0.0] * round(0.02 / DT)
    while True:
        target = fast if x < 0.005 else slow
        v = min(v + acceleration * DT, target) if v < target else max(v - acceleration * DT, target)
        v = min(v, math.sqrt(max(2.0 * acceleration * (0.010 - x), 0.0)))
        if v <= 0.0:
            break
        x += v * DT
        speeds.append(v)
    forward = np.concatenate([np.cumsum(speeds) * DT, np.full(round(0.05 / DT), x)])
    back = back_and_forth(DT, 0.0, x, fast, acceleration, dwell=0.0, lead_in=0.02)
    half = back.position.size // 2
    pos = np.concatenate([forward, back.position[half:]])  # from x back to 0
    vel = np.gradient(pos, DT)
    return Reference(pos, vel, np.gradient(vel, DT))


def test_a_run_with_a_feed_override_is_mapped_at_both_feeds_without_a_stated_feed():
    # an export states no feed: the run's feed is the slowest it holds, so the slow half of
    # the stroke is mapped too (with the fastest feed it was left out: 5 of 10 mm)
    trace = idle_run(run=1, reference=two_feeds())
    trace = dataclasses.replace(trace, meta=dataclasses.replace(trace.meta, feed_rate=None))
    fmap = from_runs([trace], 0)
    assert fmap.cover_speed == pytest.approx(0.8 * 0.01, rel=0.01)
    low, high = fmap.coverage(1)
    assert low < 0.0006
    assert high > 0.0094
    c = fmap.bin_centres
    slow_half = np.flatnonzero(np.isfinite(fmap.positive) & (c > 0.0055) & (c < 0.0094))
    assert slow_half.size > 35
    err = fmap.positive[slow_half] - true_positive(c[slow_half])
    assert np.max(np.abs(err)) < 0.1


def test_per_run_deviation_and_discard(noisy_runs):
    traces, noises, drops = noisy_runs
    fmap = from_runs(traces, 2)
    assert fmap.runs == (1, 2, 3, 4, 5)
    assert fmap.discarded == (1, 2)
    pert = np.stack([added(noises, drops, fmap, r) for r in range(5)])
    mean_kept = pert[2:].mean(axis=0)
    covered = np.isfinite(np.vstack([fmap.positive, fmap.negative]))
    for r in range(5):
        expected = np.sqrt(np.mean((pert[r] - mean_kept)[covered] ** 2))
        assert fmap.per_run_deviation[r] == pytest.approx(expected, rel=0.05)
    # kept runs scatter by σ·sqrt(1 - 1/3) about their mean; warm-up runs sit 8 N lower
    assert np.all(np.abs(fmap.per_run_deviation[2:] / (SIGMA * np.sqrt(2 / 3)) - 1) < 0.15)
    assert np.all(fmap.per_run_deviation[:2] > WARMUP_DROP)
    # the map is the truth plus the mean scatter of the kept runs, not of the warm-up runs
    c = fmap.bin_centres
    ok = np.flatnonzero(covered[0])[1:-1]
    np.testing.assert_allclose(fmap.positive[ok], true_positive(c[ok]) + mean_kept[0, ok],
                               atol=0.1)
    everything = from_runs(traces, 0)
    shift = everything.positive[ok] - fmap.positive[ok]
    np.testing.assert_allclose(shift, pert[:, 0, ok].mean(axis=0) - mean_kept[0, ok], atol=0.1)
    assert np.mean(shift) == pytest.approx(-2 / 5 * WARMUP_DROP, abs=0.3)


def test_compensated_idle_run_is_flat_and_standstill_is_invalid(clean_run):
    fmap = from_runs([clean_run], 0)
    est = make_observer("medob", STAGE, friction=fmap).estimate(clean_run)
    # table speed at the instants the estimate describes
    shift = round(est.delay / DT)
    speed = np.abs(np.gradient(clean_run.table_position, DT))
    speed = np.concatenate([np.full(shift, speed[0]), speed[:-shift]])
    feed_speed = 0.02  # the fixture's feed
    feed = est.valid & (speed >= 0.99 * feed_speed)
    assert np.max(np.abs(est.force[feed])) < 0.6
    assert np.sqrt(np.mean(est.force[feed] ** 2)) < 0.05
    # ramps from a quarter of the feed are compensated with the feed map; the velocity
    # dependence of friction shows there
    ramps = est.valid & (speed < 0.99 * feed_speed)
    assert ramps.sum() > 100
    assert np.max(np.abs(est.force[ramps])) < 1.5
    assert (est.status == SLOW).sum() > 1000  # dwell, lead-in and the slowest ramp parts
    raw = make_observer("medob", STAGE).estimate(clean_run)
    assert np.sqrt(np.mean(raw.force[est.valid] ** 2)) > 30.0


def test_uncovered_positions_are_refused_with_the_ranges(clean_run):
    fmap = from_runs([clean_run], 0)
    longer = back_and_forth(DT, 0.0, 0.012, 0.02, 0.5)
    trace = idle_run(reference=longer)
    obs = make_observer("medob", STAGE, friction=fmap)
    with pytest.raises(ValueError, match=r"towards \+x the trace needs \[10\.\d+, 11\.\d+\] mm"
                                         r" but the friction map covers \[0\.\d+, 9\.9\d+\] mm"):
        obs.estimate(trace)


def test_uncovered_direction_is_refused(clean_run):
    # a map from a run that only moves towards +x
    stop = int(np.flatnonzero(REFERENCE.position >= 0.010 - 1e-12)[0]) + 400
    forward = Reference(*(a[:stop] for a in (REFERENCE.position, REFERENCE.velocity,
                                              REFERENCE.acceleration)))
    fmap = from_runs([idle_run(reference=forward)], 0)
    assert fmap.coverage(-1) is None
    with pytest.raises(ValueError, match=r"towards -x .* covers nothing"):
        make_observer("dob", STAGE, friction=fmap).estimate(clean_run)


def test_refused_chunk_leaves_the_observer_unchanged(clean_run):
    fmap = from_runs([clean_run], 0)
    obs = make_observer("medob", STAGE, friction=fmap)
    tr = clean_run
    first = obs.process(tr.current[:5000], tr.motor_angle[:5000], tr.table_position[:5000])
    before = obs._state.copy()
    with pytest.raises(ValueError, match="does not cover"):
        obs.process(tr.current[5000:6000], tr.motor_angle[5000:6000],
                    tr.table_position[5000:6000] + 0.02)
    np.testing.assert_array_equal(obs._state, before)
    rest = obs.process(tr.current[5000:], tr.motor_angle[5000:], tr.table_position[5000:])
    np.testing.assert_array_equal(np.concatenate([first, rest]),
                                  make_observer("medob", STAGE, friction=fmap).estimate(tr).force)


def test_lookup_interpolates_between_bin_centres_and_refuses_outside():
    fmap = FrictionMap(position_start=0.0, bin_width=1e-4,
                       positive=np.array([np.nan, 10.0, 20.0, 40.0, np.nan]),
                       negative=np.array([-5.0, -5.0, -7.0, np.nan, np.nan]),
                       min_speed=1e-3, velocity_cutoff=20.0,
                       provenance=FrictionProvenance(method="medob"))
    assert fmap.coverage(1) == pytest.approx((1e-4, 4e-4))
    got = fmap.lookup([1.5e-4, 2.0e-4, 3.0e-4, 3.5e-4, 1.2e-4], 1)
    np.testing.assert_allclose(got, [10.0, 15.0, 30.0, 40.0, 10.0])
    np.testing.assert_allclose(fmap.lookup([0.5e-4, 2.5e-4], [-1, -1]), [-5.0, -7.0])
    np.testing.assert_allclose(fmap.lookup([4.9e-4], 1), [40.0])  # within one bin: edge value
    with pytest.raises(ValueError, match=r"towards \+x needed \[0\.550, 0\.550\] mm"):
        fmap.lookup([5.5e-4], 1)
    with pytest.raises(ValueError, match="direction must be"):
        fmap.lookup([2e-4], 0)


def test_save_load_round_trip(noisy_runs, tmp_path):
    traces, _, _ = noisy_runs
    fmap = from_runs(traces[:3], 1, bin_width=50e-6)
    path = save_friction(fmap, tmp_path / "maps" / "friction.parquet")
    assert sorted(p.name for p in path.parent.iterdir()) == ["friction.parquet"]
    assert METADATA_KEY in pq.read_schema(path).metadata
    back = load_friction(path)
    for f in dataclasses.fields(FrictionMap):
        a, b = getattr(fmap, f.name), getattr(back, f.name)
        if isinstance(a, np.ndarray):
            np.testing.assert_array_equal(a, b)
        else:
            assert a == b, f.name
    x = np.linspace(0.001, 0.009, 50)
    np.testing.assert_array_equal(fmap.lookup(x, 1), back.lookup(x, 1))
    pq.write_table(pq.read_table(path).replace_schema_metadata({}), tmp_path / "plain.parquet")
    with pytest.raises(ValueError, match="not a cutforce friction map"):
        load_friction(tmp_path / "plain.parquet")


def test_bad_requests(clean_run):
    with pytest.raises(ValueError, match="at least one must remain"):
        from_runs([clean_run, clean_run], 2)
    with pytest.raises(ValueError, match="'friction' is set by build_friction_map"):
        from_runs([clean_run], 0, friction=None)
    still = simulate_bench(PLANT, DT, 2000, fine_steps=FINE)
    with pytest.raises(ValueError, match="does not move"):
        from_runs([still.trace], 0)


# -- the file schema: this version's files and those of cutforce 0.1.0 --------------------------

DATA = Path(__file__).parent / "data" / "friction"


def rewrite_meta(src, dst, change):
    """Copy a map file with its metadata changed by ``change(meta)``."""
    table = pq.read_table(src)
    meta = json.loads(table.schema.metadata[METADATA_KEY])
    change(meta)
    pq.write_table(table.replace_schema_metadata({METADATA_KEY: json.dumps(meta).encode()}),
                   dst)
    return dst


def test_maps_written_by_cutforce_0_1_0_are_read_with_their_provenance():
    # written by `cutforce demo` of cutforce 0.1.0 (format 1, an untyped info dict)
    kalman = load_friction(DATA / "v1-07000-kalman-lag.parquet")
    made = kalman.provenance
    assert (kalman.method, kalman.lag_compensation) == ("kalman", True)
    assert (made.cutoff, made.order) == (2000.0, 2)
    assert made.motor_resolution == pytest.approx(2 * np.pi / 131072)
    assert made.table_resolution == 20e-9
    assert kalman.runs == (1, 2, 3, 4, 5)
    assert kalman.discarded == (1, 2)
    assert len(made.motions) == 5
    assert all(m.directions == (1,) for m in made.motions)
    assert kalman.feed_speed == pytest.approx(7e-3, rel=1e-3)  # 7000 min^-1, 2 × 30 µm
    assert made.stage == "stage.toml"
    assert len(made.stage_fingerprint) == 16
    assert made.inputs[0].endswith("idle-07000-run1.parquet")
    raw = load_friction(DATA / "v1-02000-medob-raw.parquet")
    assert (raw.method, raw.lag_compensation) == ("medob", False)
    assert raw.feed_speed == pytest.approx(2e-3, rel=1e-3)
    # the map itself: lookups work on the stored curves
    lo, hi = kalman.coverage(1)
    assert np.all(np.isfinite(kalman.lookup(np.linspace(lo, hi, 20), 1)))


def test_a_map_saved_again_is_format_2_and_reads_back_equal(tmp_path):
    old = load_friction(DATA / "v1-07000-kalman-lag.parquet")
    path = save_friction(old, tmp_path / "again.parquet")
    assert json.loads(pq.read_schema(path).metadata[METADATA_KEY])["format"] == 2
    again = load_friction(path)
    assert again.provenance == old.provenance
    np.testing.assert_array_equal(again.run_curves, old.run_curves)


@pytest.mark.parametrize(("source", "change", "message"), [
    ("v1-07000-kalman-lag.parquet", lambda m: m.pop("bin_width"), r"field 'bin_width'"),
    ("v1-07000-kalman-lag.parquet", lambda m: m.pop("method"), r"field 'method' is missing"),
    ("v1-07000-kalman-lag.parquet", lambda m: m["info"]["observer"].update(order="two"),
     r"field 'provenance.order'"),
    ("v1-07000-kalman-lag.parquet", lambda m: m.update(format=7), r"format 7, expected 1 or 2"),
    ("v1-07000-kalman-lag.parquet",
     lambda m: m["info"]["cutforce"]["feed_motion"][0]["ranges"].update(up=[0, 1]),
     r"field 'provenance.motions.0.ranges.up'"),
])
def test_a_damaged_map_is_refused_naming_the_field(tmp_path, source, change, message):
    bad = rewrite_meta(DATA / source, tmp_path / "bad.parquet", change)
    with pytest.raises(ValueError, match=message) as info:
        load_friction(bad)
    assert str(info.value).startswith(f"{bad}: ")
    assert "\n" not in str(info.value)


def test_a_format_2_field_of_the_wrong_type_or_unknown_is_refused(tmp_path):
    good = save_friction(load_friction(DATA / "v1-02000-medob-raw.parquet"),
                         tmp_path / "good.parquet")
    wrong = rewrite_meta(good, tmp_path / "wrong.parquet",
                         lambda m: m["provenance"].update(lag_compensation="maybe"))
    with pytest.raises(ValueError, match=r"field 'provenance.lag_compensation'"):
        load_friction(wrong)
    newer = rewrite_meta(good, tmp_path / "newer.parquet",
                         lambda m: m["provenance"].update(spindle_speed=7000))
    with pytest.raises(ValueError, match=r"'provenance.spindle_speed' is unknown"):
        load_friction(newer)
    with pytest.raises(ValueError, match="friction map not found"):
        load_friction(tmp_path / "missing.parquet")
    (tmp_path / "text.parquet").write_text("not parquet")
    with pytest.raises(ValueError, match="cannot read friction map"):
        load_friction(tmp_path / "text.parquet")
