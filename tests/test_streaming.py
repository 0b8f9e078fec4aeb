"""Streamed reads in constant memory: chunks joined equal the batch read bit for bit, for every
format, with chunk boundaries anywhere (inside gaps, in the line parser's fallback), and the
same located errors either way."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from test_readers import HEADER, MAPPING, RAD_PER_COUNT

from cutforce.io import SignalMapping, open_trace, read_file, save_trace
from cutforce.io.errors import BadValueError, TraceFormatError
from cutforce.trace import Trace, TraceMeta

N = 12_000


def columns(n: int = N) -> dict[str, np.ndarray]:
    k = np.arange(n)
    rng = np.random.default_rng(7)
    x_nm = np.rint(2e6 * np.sin(2 * np.pi * k / 8000)).astype(np.int64)
    return {
        "t_us": k * 50,
        "iq_cmd_mA": np.round(1500 * np.sin(k / 30) + rng.normal(0, 50, n), 3),
        "motor_enc_cnt": np.rint(x_nm * 1e-9 / (0.005 / (2 * np.pi)) / RAD_PER_COUNT).astype(
            np.int64
        ),
        "scale_pos_nm": x_nm,
        "fx_dyn_N": np.round(rng.normal(0, 10, n), 5),
    }


def write_csv(path: Path, data: dict[str, np.ndarray], delimiter: str = ",",
              rows: np.ndarray | None = None, preamble: str = "# exported\n") -> Path:
    index = np.arange(len(data["t_us"])) if rows is None else rows
    cols = [[str(v) for v in data[h][index]] for h in HEADER]
    body = "\n".join(delimiter.join(r) for r in zip(*cols, strict=True))
    path.write_text(preamble + delimiter.join(HEADER) + "\n" + body + "\n", encoding="utf-8")
    return path


def assert_chunks_equal_batch(path: Path, mapping: SignalMapping | None,
                              sizes: tuple[int, ...] = (1000, 4097, 5000), **options) -> None:
    result = read_file(path, mapping, **options)
    batch = result.trace
    for size in sizes:
        stream = open_trace(path, mapping, chunk_size=size, **options)
        chunks = list(stream)
        assert len(chunks) > 1, size
        for name, values in batch.channels().items():
            joined = np.concatenate([getattr(c, name) for c in chunks])
            assert joined.tobytes() == values.tobytes(), (size, name)
        assert all(c.meta == batch.meta for c in chunks)
        assert stream.time_base == result.time_base


def test_csv_pyarrow_path_chunks_equal_batch(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "servo.csv", columns())
    assert_chunks_equal_batch(path, MAPPING)
    # Without signals.sample_period, the first PERIOD_WINDOW steps measure the period.
    assert_chunks_equal_batch(path, MAPPING.model_copy(update={"sample_period": None}))


def test_csv_line_parser_chunks_equal_batch(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "servo.txt", columns(), delimiter="  ")  # whitespace runs
    assert_chunks_equal_batch(path, MAPPING)
    assert read_file(path, MAPPING).trace.meta.extra["delimiter"] == "whitespace"


def test_csv_fallback_beyond_the_head_resumes_where_pyarrow_stopped(tmp_path: Path) -> None:
    path = write_csv(tmp_path / "late.csv", columns())
    lines = path.read_text(encoding="utf-8").split("\n")
    lines.insert(9000, "# operator paused the log here")  # far beyond the first 64 KiB
    path.write_text("\n".join(lines), encoding="utf-8")
    assert_chunks_equal_batch(path, MAPPING)
    assert len(read_file(path, MAPPING).trace) == N


@pytest.mark.parametrize(
    ("cell", "pattern"),
    [
        ("n/a", r"'n/a' is not a number \(column 'fx_dyn_N', row 10003\)"),
        ("", r"empty cell in column 'fx_dyn_N' at row 10003"),
        ("nan", r"NaN in column 'fx_dyn_N' at row 10003"),
        ("1e999", r"inf in column 'fx_dyn_N' at row 10003"),
    ],
)
def test_csv_bad_cell_beyond_the_head_named_by_its_row(
    tmp_path: Path, cell: str, pattern: str
) -> None:
    path = write_csv(tmp_path / "bad.csv", columns())
    lines = path.read_text(encoding="utf-8").split("\n")
    cells = lines[10002].split(",")  # data row 10001: line 10003
    cells[4] = cell
    lines[10002] = ",".join(cells)
    path.write_text("\n".join(lines), encoding="utf-8")
    with pytest.raises(BadValueError, match=r"bad\.csv: " + pattern):
        read_file(path, MAPPING)
    with pytest.raises(BadValueError, match=r"bad\.csv: " + pattern):
        list(open_trace(path, MAPPING, chunk_size=3000))


def test_gaps_across_chunk_boundaries(tmp_path: Path) -> None:
    keep = np.ones(N, dtype=bool)
    keep[[4999, 5000, 5001, 7000, 9998]] = False  # around the boundaries of 5000-row chunks
    path = write_csv(tmp_path / "gaps.csv", columns(), rows=np.flatnonzero(keep))
    with pytest.raises(TraceFormatError, match=r"gap in time \(column 't_us'\) before row 5002"):
        list(open_trace(path, MAPPING, chunk_size=5000))
    assert_chunks_equal_batch(path, MAPPING, sizes=(4999, 5000, 5001), allow_gaps=True)
    gaps = read_file(path, MAPPING, allow_gaps=True).time_base.gaps
    assert [(g.index, g.row, g.missing) for g in gaps] == [
        (4999, "row 5002", 3), (6997, "row 7000", 1), (9994, "row 9997", 1),
    ]


def test_foreign_parquet_chunks_equal_batch(tmp_path: Path) -> None:
    path = tmp_path / "logger.parquet"
    pq.write_table(pa.table(columns()), path, row_group_size=3000)
    assert_chunks_equal_batch(path, MAPPING)


def test_tdms_chunks_equal_batch(tmp_path: Path) -> None:
    nptdms = pytest.importorskip("nptdms")
    data = columns()
    props = {"wf_increment": 50e-6, "wf_start_offset": 0.0}
    path = tmp_path / "servo.tdms"
    with nptdms.TdmsWriter(path) as writer:
        for start in range(0, N, 2500):  # several segments
            writer.write_segment([
                nptdms.ChannelObject("X1", name, data[name][start : start + 2500],
                                     properties=props)
                for name in HEADER[1:]
            ])  # fmt: skip
    mapping = MAPPING.model_copy(update={"time": None})
    assert_chunks_equal_batch(path, mapping)
    assert read_file(path, mapping).channels["current"].stated_period == 50e-6


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_own_trace_files_chunks_equal_batch(tmp_path: Path, suffix: str) -> None:
    data = columns()
    rng = np.random.default_rng(1)
    trace = Trace(
        time=np.arange(N) / 20000.0, current=data["iq_cmd_mA"] * 1e-3,
        motor_angle=data["motor_enc_cnt"] * RAD_PER_COUNT,
        table_position=data["scale_pos_nm"] * 1e-9, force_measured=rng.normal(0, 1, N),
        force_true=rng.normal(0, 1, N),
        meta=TraceMeta(sample_period=1 / 20000.0, preset="paper2016", scenario="cut", seed=3),
    )  # fmt: skip
    path = save_trace(trace, tmp_path / f"cut{suffix}")
    assert_chunks_equal_batch(path, None)
    read = read_file(path).trace
    assert read.force_true is not None
    assert read.force_true.tobytes() == trace.force_true.tobytes()
    assert read.meta.scenario == "cut"
    assert read.meta.sample_period == 1 / 20000.0


def test_empty_and_single_sample_files(tmp_path: Path) -> None:
    empty = tmp_path / "empty.parquet"
    names = ["time", "current", "motor_angle", "table_position"]
    pq.write_table(pa.table({n: pa.array([], pa.float64()) for n in names}), empty)
    with pytest.raises(TraceFormatError, match=r"empty\.parquet: 0 sample\(s\): cannot tell"):
        read_file(empty)
    assert len(read_file(empty, SignalMapping(sample_period=1e-3)).trace) == 0
    assert list(open_trace(empty, SignalMapping(sample_period=1e-3))) == []
    one = tmp_path / "one.parquet"
    pq.write_table(pa.table({n: [0.0] for n in names}), one)
    with pytest.raises(TraceFormatError, match=r"one\.parquet: 1 sample\(s\)"):
        read_file(one)
    assert read_file(one, SignalMapping(sample_period=1e-3)).time_base.sample_period == 1e-3


# --------------------------------------------------------------------------------------------
# Reading ahead in a thread


def test_read_ahead_keeps_order_and_raises_where_the_stream_failed():
    import threading

    from cutforce.io.prefetch import read_ahead

    assert list(read_ahead(range(50), depth=3)) == list(range(50))

    def failing():
        yield from range(5)
        raise BadValueError("bad.csv: NaN in column 'x' at row 7")

    seen = []

    def consume() -> None:
        for item in read_ahead(failing()):
            seen.append(item)

    with pytest.raises(BadValueError, match="row 7"):
        consume()
    assert seen == list(range(5))
    produced = []

    def endless():
        k = 0
        while True:
            produced.append(k)
            yield k
            k += 1

    stream = read_ahead(endless(), depth=2)
    assert next(stream) == 0
    stream.close()  # the caller stops early: the thread ends
    assert not any(t.name == "cutforce-read-ahead" for t in threading.enumerate())
    assert len(produced) <= 5
    with pytest.raises(ValueError, match="depth must be >= 1"):
        next(read_ahead([], depth=0))
