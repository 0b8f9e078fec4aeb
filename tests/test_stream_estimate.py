"""Streaming estimation end to end: chunked estimates, friction maps, feeds and scores equal the
in-memory results (bit for bit where the arithmetic is the same, to rounding where a filter
runs blockwise), and streamed outputs read back exactly what the batch writer writes."""

from __future__ import annotations

import dataclasses
import math
import os
from types import SimpleNamespace

import numpy as np
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cutforce.estimation import (
    EstimateWriter,
    EstimatorSettings,
    FeedTracker,
    SpeedHistogram,
    StreamingEstimator,
    build_friction_map,
    estimate_force,
    feed_motion,
    load_estimate,
    write_estimate,
)
from cutforce.evaluation import score
from cutforce.evaluation import streaming as streaming_score
from cutforce.evaluation.filters import comparison_filter, comparison_sos
from cutforce.evaluation.streaming import StreamingScore, overlap_samples
from cutforce.simulation import load_preset, nominal_stage, simulate
from cutforce.trace import Trace

SPEED = 7000.0


@pytest.fixture(scope="module")
def bench() -> SimpleNamespace:
    """A short paper2016 cut, its idle runs, and MEDOB/Kalman maps with and without lag."""
    cfg = load_preset("paper2016")
    stage = nominal_stage(cfg)
    idle = [simulate(cfg, "idle", spindle_speed=SPEED, run=k, seed=10 + k, duration=0.2)
            .without_truth() for k in range(1, 6)]  # fmt: skip
    cut = simulate(cfg, "cut", spindle_speed=SPEED, run=6, seed=16, duration=0.2).without_truth()
    maps = {}
    for method in ("medob", "kalman"):
        for lag in (True, False):
            options = EstimatorSettings(method=method, lag_compensation=lag)
            maps[method, lag] = build_friction_map(idle, stage, options)
    return SimpleNamespace(cfg=cfg, stage=stage, idle=idle, cut=cut, maps=maps)


def split(trace: Trace, sizes: list[int]) -> list[Trace]:
    """Cut a trace into chunks of the given sizes (repeated), the rest in the last one."""
    chunks, start, k = [], 0, 0
    while start < len(trace):
        stop = min(len(trace), start + sizes[k % len(sizes)])
        chunks.append(trace.slice(start, stop))
        start, k = stop, k + 1
    return chunks


def joined(estimates: list) -> dict[str, np.ndarray]:
    return {name: np.concatenate([getattr(e, name) for e in estimates])
            for name in ("time", "force", "valid", "status", "force_measured")}


# -- the streaming estimator ------------------------------------------------------------------


@settings(max_examples=20, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 3000), min_size=1, max_size=6),
    method=st.sampled_from(["medob", "kalman"]),
    lag=st.booleans(),
    with_friction=st.booleans(),
)
def test_any_chunking_gives_estimate_force_bit_for_bit(bench, sizes, method, lag, with_friction):
    options = EstimatorSettings(method=method, lag_compensation=lag)
    fmap = bench.maps[method, lag] if with_friction else None
    whole = estimate_force(bench.cut, bench.stage, fmap, options)
    estimator = StreamingEstimator(bench.stage, fmap, options)
    parts = [estimator.process(chunk) for chunk in split(bench.cut, sizes)]
    got = joined(parts)
    for name in ("time", "force", "valid", "status"):
        np.testing.assert_array_equal(got[name], getattr(whole, name), err_msg=name)
    np.testing.assert_array_equal(got["force_measured"], whole.force_measured)  # NaN == NaN
    assert all(p.delay == whole.delay and p.method == whole.method for p in parts)
    np.testing.assert_array_equal(parts[-1].lpf_sos, whole.lpf_sos)
    assert estimator.finish() == len(bench.cut)
    assert estimator.observer_ is None  # starts over at the next chunk


def test_the_reference_moves_by_the_delay_across_chunks(bench):
    estimator = StreamingEstimator(bench.stage, bench.maps["medob", True])
    first = estimator.process(bench.cut.slice(0, 5))  # shorter than the 15-sample delay
    second = estimator.process(bench.cut.slice(5, 40))
    shift = first.delay_samples
    assert shift == 15
    assert np.isnan(first.force_measured).all()
    measured = np.concatenate([first.force_measured, second.force_measured])
    np.testing.assert_array_equal(measured[shift:], bench.cut.force_measured[: 40 - shift])
    assert np.isnan(measured[:shift]).all()
    np.testing.assert_array_equal(second.time, bench.cut.time[5:40] - first.delay)


def test_a_refused_chunk_names_the_file_and_leaves_the_stream_as_it_was(bench):
    fmap = bench.maps["medob", True]
    estimator = StreamingEstimator(bench.stage, fmap)
    chunks = split(bench.cut, [4000])
    first = estimator.process(chunks[0])
    far = dataclasses.replace(chunks[1], table_position=chunks[1].table_position + 0.5,
                              meta=dataclasses.replace(chunks[1].meta, source="cut.csv"))
    with pytest.raises(ValueError, match=r"^cut\.csv: friction map does not cover the trace"):
        estimator.process(far)
    rest = [estimator.process(c) for c in chunks[1:]]
    whole = estimate_force(bench.cut, bench.stage, fmap)
    np.testing.assert_array_equal(joined([first, *rest])["force"], whole.force)


def test_chunks_of_another_period_or_reference_are_refused(bench):
    estimator = StreamingEstimator(bench.stage)
    estimator.process(bench.cut.slice(0, 100))
    other = dataclasses.replace(bench.cut.slice(100, 200),
                                meta=dataclasses.replace(bench.cut.meta, sample_period=1e-4))
    with pytest.raises(ValueError, match=r"chunk sample_period 0\.0001 s differs from the"
                                         r" stream's 5e-05 s"):
        estimator.process(other)
    bare = dataclasses.replace(bench.cut.slice(100, 200), force_measured=None)
    with pytest.raises(ValueError, match="force_measured is in some chunks"):
        estimator.process(bare)
    with pytest.raises(ValueError, match="after the first chunk"):
        _ = StreamingEstimator(bench.stage).delay


# -- the streamed score -------------------------------------------------------------------------


def streamed_score(estimate, sizes, block=streaming_score.BLOCK_SAMPLES):
    scorer = StreamingScore(block)
    for start, stop in zip([0, *np.cumsum(sizes)[:-1]], np.cumsum(sizes), strict=True):
        scorer.add(dataclasses.replace(estimate, **{
            name: getattr(estimate, name)[start:stop]
            for name in ("time", "force", "valid", "status", "force_measured")
            if getattr(estimate, name) is not None
        }))  # fmt: skip
    return scorer


def sizes_for(n: int, sizes: list[int]) -> list[int]:
    out, total, k = [], 0, 0
    while total < n:
        out.append(min(sizes[k % len(sizes)], n - total))
        total, k = total + out[-1], k + 1
    return out


@settings(max_examples=15, deadline=None)
@given(sizes=st.lists(st.integers(1, 5000), min_size=1, max_size=5), gap=st.booleans())
def test_the_streamed_score_equals_score_to_rounding(bench, sizes, gap):
    estimate = estimate_force(bench.cut, bench.stage, bench.maps["medob", True])
    if gap:  # an invalid stretch: two valid ones, the longer one is scored
        valid = estimate.valid.copy()
        valid[2500:2600] = False
        estimate = dataclasses.replace(estimate, valid=valid)
    # small blocks, so that a 0.2 s trace crosses several block boundaries
    scorer = streamed_score(estimate, sizes_for(len(estimate), sizes), block=1000)
    got, want = scorer.result(), score(estimate)
    assert got.force_peak == want.force_peak
    assert got.force_mean == pytest.approx(want.force_mean, rel=1e-12)
    assert math.isfinite(want.error_std)
    assert got.error_std == pytest.approx(want.error_std, rel=1e-12)
    assert scorer.samples == len(estimate)
    assert scorer.valid == int(estimate.valid.sum())


def test_the_blockwise_filter_equals_the_whole_stretch_filter_to_rounding():
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.normal(0, 1, 30_000))
    sos = comparison_sos(50e-6)
    overlap = overlap_samples(sos)
    assert 1000 < overlap < 3000  # 400 Hz, 8th order, at 20 kHz
    whole = comparison_filter(x, 50e-6)
    a, b = 10_000, 20_000
    block = comparison_filter(x[a - overlap : b + overlap], 50e-6)[overlap:-overlap]
    scale = np.max(np.abs(whole))
    assert np.max(np.abs(block - whole[a:b])) <= 1e-13 * scale
    short = comparison_filter(x[a - 50 : b + 50], 50e-6)[50:-50]  # too little overlap
    assert np.max(np.abs(short - whole[a:b])) > 1e-6 * scale


def test_the_streamed_score_without_reference_or_valid_samples(bench):
    estimate = estimate_force(bench.cut, bench.stage, bench.maps["medob", True])
    bare = dataclasses.replace(estimate, force_measured=None)
    got = streamed_score(bare, [777] * (len(bare) // 777 + 1)).result()
    want = score(bare)
    assert math.isnan(got.error_std)
    assert math.isnan(want.error_std)
    assert got.force_peak == want.force_peak
    none = dataclasses.replace(estimate, valid=np.zeros(len(estimate), dtype=bool))
    assert all(math.isnan(v) for v in streamed_score(none, [len(none)]).result())
    short = dataclasses.replace(estimate, valid=np.arange(len(estimate)) < 1500)  # < 100 ms
    assert math.isnan(streamed_score(short, [len(short)]).result().error_std)
    assert math.isnan(score(short).error_std)


# -- feed speed from a histogram -----------------------------------------------------------------


def test_the_speed_histogram_resolves_percentiles_to_a_quarter_of_its_bin():
    rng = np.random.default_rng(0)
    speed = np.abs(rng.normal(5e-3, 2e-3, 200_000))
    histogram = SpeedHistogram()
    for part in np.array_split(speed, 7):
        histogram.add(part)
    assert histogram.total == speed.size
    for q in (1.0, 50.0, 99.0):
        want = np.sort(speed)[math.floor(q / 100 * (speed.size - 1))]
        assert histogram.percentile(q) == pytest.approx(want, rel=2.0**-12)
    edges = SpeedHistogram.bins(np.array([0.0, 2.0**-31, 2.0**-30, 1e-3, 1e3]))
    assert edges[0] == edges[1] == 0
    assert edges[2] == 1
    assert SpeedHistogram.centre(int(edges[3])) == pytest.approx(1e-3, rel=2.0**-11)
    assert math.isnan(SpeedHistogram().percentile(50.0))


@settings(max_examples=15, deadline=None)
@given(sizes=st.lists(st.integers(1, 4000), min_size=1, max_size=5))
def test_feed_motion_streamed_equals_in_memory_bit_for_bit(bench, sizes):
    run = bench.idle[2]
    tracker = FeedTracker()
    for chunk in split(run, sizes):
        tracker.add(chunk)
    assert tracker.result() == feed_motion(run)


def test_feed_motion_is_the_sorted_figure_within_the_histogram_resolution(bench):
    run = bench.idle[2]
    motion = feed_motion(run)
    assert motion.feed_speed == pytest.approx(abs(run.meta.feed_rate), rel=2e-3)
    assert list(motion.ranges) == [1]


# -- friction maps from streams ----------------------------------------------------------------


def streams(traces: list[Trace], sizes: list[int]) -> list:
    return [lambda t=t: iter(split(t, sizes)) for t in traces]


@settings(max_examples=6, deadline=None)
@given(sizes=st.lists(st.integers(200, 4000), min_size=1, max_size=3), feed=st.booleans())
def test_friction_maps_from_streams_equal_the_in_memory_maps(bench, sizes, feed):
    runs = bench.idle
    if not feed:  # foreign runs: the binning feed from the histogram, a pass more
        runs = [dataclasses.replace(r, meta=dataclasses.replace(r.meta, feed_rate=None))
                for r in runs]
    whole = build_friction_map(runs, bench.stage)
    streamed = build_friction_map(streams(runs, sizes), bench.stage)
    np.testing.assert_array_equal(streamed.run_curves, whole.run_curves)
    np.testing.assert_array_equal(streamed.positive, whole.positive)
    assert streamed.position_start == whole.position_start
    assert streamed.provenance == whole.provenance
    assert (streamed.min_speed, streamed.cover_speed) == (whole.min_speed, whole.cover_speed)


def test_friction_map_passes_and_progress(bench):
    seen = []
    opened = []

    def counted(t):
        def open_run():
            opened.append(t.meta.run)
            return iter(split(t, [1500]))
        return open_run

    build_friction_map([counted(t) for t in bench.idle], bench.stage, progress=seen.append)
    assert len(opened) == 2 * len(bench.idle)  # feed known: a survey and a binning pass
    assert seen == sorted(seen)
    assert seen[-1] == 1.0
    foreign = [dataclasses.replace(r, meta=dataclasses.replace(r.meta, feed_rate=None))
               for r in bench.idle]
    opened.clear()
    build_friction_map([counted(t) for t in foreign], bench.stage)
    assert len(opened) == 3 * len(bench.idle)  # and one for the kept range


# -- the streamed writer -------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_streamed_files_read_back_what_the_batch_writer_writes(bench, tmp_path, suffix):
    estimate = estimate_force(bench.cut, bench.stage, bench.maps["medob", True])
    batch = write_estimate(estimate, tmp_path / f"batch{suffix}", {"source": "x"})
    with EstimateWriter(tmp_path / f"stream{suffix}", {"source": "x"}) as writer:
        estimator = StreamingEstimator(bench.stage, bench.maps["medob", True])
        for chunk in split(bench.cut, [999, 1]):
            writer.write(estimator.process(chunk))
    a, b = load_estimate(batch), load_estimate(writer.path)
    assert list(a.columns) == list(b.columns) == ["time", "force", "force_measured", "valid",
                                                  "friction_margin"]  # fmt: skip
    for name in a.columns:
        np.testing.assert_array_equal(a.columns[name], b.columns[name], err_msg=name)
    np.testing.assert_array_equal(b.columns["force"], estimate.force)
    np.testing.assert_array_equal(b.columns["force_measured"], estimate.force_measured)
    assert a.meta == b.meta
    assert sorted(os.listdir(tmp_path)) == sorted([batch.name, writer.path.name])


def test_csv_estimates_are_plain_text_that_reads_back_exactly(tmp_path):
    values = np.array([1.0, 0.1, 1e-5, -0.0, np.nan, 5e-324, 1.7976931348623157e308,
                       0.30000000000000004, 1e21, 123456.789, -2.5e-10])
    n = values.size
    estimate = SimpleNamespace(time=np.arange(n) * 5e-5, force=values, force_measured=values[::-1],
                               valid=np.arange(n) % 2 == 0, method="medob", delay=7.5e-4,
                               sample_period=5e-5, lpf_sos=np.zeros((2, 6)),
                               friction_margin=None)
    path = write_estimate(estimate, tmp_path / "f.csv")  # type: ignore[arg-type]
    lines = path.read_text().splitlines()
    assert lines[0] == "time,force,force_measured,valid"  # no quotes
    assert lines[1].endswith(",true")
    assert lines[2].endswith(",false")
    assert "nan" in lines[5].split(",")
    back = load_estimate(path).columns
    np.testing.assert_array_equal(back["force"], values)
    np.testing.assert_array_equal(back["valid"], estimate.valid)
    assert np.signbit(back["force"][3])  # -0.0 stays negative
    table = pacsv.read_csv(path)  # another reader, no options
    np.testing.assert_array_equal(table.column("force").to_numpy(), values)
    assert table.column("valid").to_pylist() == estimate.valid.tolist()
    loaded = np.genfromtxt(path, delimiter=",", names=True, dtype=None, encoding="utf-8")
    np.testing.assert_array_equal(loaded["force"], values)


def test_csv_rows_are_the_bytes_of_pyarrows_csv_writer_in_any_batching(tmp_path, monkeypatch):
    import io

    import pyarrow as pa

    from cutforce.estimation import estimates

    rng = np.random.default_rng(5)
    n = 1000
    columns = {"time": np.arange(n) * 5e-5, "force": rng.normal(0, 50, n) ** 3,
               "force_measured": np.where(rng.random(n) < 0.1, np.nan, rng.normal(0, 1, n)),
               "valid": rng.random(n) < 0.9}  # fmt: skip
    estimate = SimpleNamespace(**columns, method="medob", delay=0.0, sample_period=5e-5,
                               lpf_sos=np.zeros((1, 6)), friction_margin=None)
    monkeypatch.setattr(estimates, "_CSV_BATCH_ROWS", 97)  # batches inside a chunk
    path = write_estimate(estimate, tmp_path / "f.csv")  # type: ignore[arg-type]
    expected = io.BytesIO()
    pacsv.write_csv(pa.table(columns), expected,
                    pacsv.WriteOptions(include_header=False, quoting_style="none"))
    header, body = path.read_bytes().split(b"\n", 1)
    assert header == b"time,force,force_measured,valid"
    assert body == expected.getvalue()


def test_csv_estimates_read_with_pandas(tmp_path):
    pandas = pytest.importorskip("pandas")
    values = np.array([0.1, 1e-5, np.nan, 0.30000000000000004])
    estimate = SimpleNamespace(time=np.arange(4) * 1.0, force=values, force_measured=None,
                               valid=np.array([True, False, True, True]), method="medob",
                               delay=0.0, sample_period=1.0, lpf_sos=np.zeros((1, 6)),
                               friction_margin=None)
    path = write_estimate(estimate, tmp_path / "f.csv")  # type: ignore[arg-type]
    frame = pandas.read_csv(path, float_precision="round_trip")
    np.testing.assert_array_equal(frame["force"].to_numpy(), values)
    assert frame["valid"].dtype == bool


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_failure_mid_stream_leaves_no_file(bench, tmp_path, suffix):
    estimate = estimate_force(bench.cut, bench.stage)
    (tmp_path / f"old{suffix}").write_text("an earlier output")
    writer = EstimateWriter(tmp_path / f"old{suffix}")

    def fail_mid_stream() -> None:
        with writer:
            writer.write(estimate)
            raise RuntimeError("stop")

    with pytest.raises(RuntimeError, match="stop"):
        fail_mid_stream()
    assert sorted(os.listdir(tmp_path)) == [f"old{suffix}"]
    assert (tmp_path / f"old{suffix}").read_text() == "an earlier output"
    with pytest.raises(ValueError, match="no rows to write"), \
            EstimateWriter(tmp_path / f"empty{suffix}"):
        pass
    assert sorted(os.listdir(tmp_path)) == [f"old{suffix}"]


def test_the_parquet_row_groups_follow_the_stream(bench, tmp_path, monkeypatch):
    from cutforce.estimation import estimates

    monkeypatch.setattr(estimates, "ROW_GROUP_ROWS", 1000)
    estimate = estimate_force(bench.cut, bench.stage)
    path = write_estimate(estimate, tmp_path / "f.parquet")
    assert pq.ParquetFile(path).metadata.num_row_groups == math.ceil(len(estimate) / 1000)
    np.testing.assert_array_equal(load_estimate(path).columns["time"], estimate.time)

