"""Fuzzing every reader: damaged, re-encoded or cut files end in data or in one line naming
the file, never in another exception type (deterministic: derandomized hypothesis)."""

from __future__ import annotations

import codecs
import math
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from exports import ScopeChannel, TraceSignal, write_scope_export, write_sinumerik_trace
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from cutforce.io import SignalMapping, describe_file, open_trace, read_file, save_trace
from cutforce.io.mapping import ColumnMap
from cutforce.trace import Trace, TraceMeta

N = 60
COUNT = 2 * math.pi / 2**17
CSV_MAPPING = SignalMapping(
    time=ColumnMap(column="t_us", scale=1e-6),
    current=ColumnMap(column="iq_cmd_mA", scale=1e-3),
    motor_angle=ColumnMap(column="motor_enc_cnt", scale=COUNT),
    table_position=ColumnMap(column="scale_pos_nm", scale=1e-9),
)
CHANNEL_MAPPING = SignalMapping(
    current=ColumnMap(column="iq_cmd", scale=1e-3),
    motor_angle=ColumnMap(column="motor_enc", scale=COUNT),
    table_position=ColumnMap(column="scale_pos", scale=1e-9),
)


def _csv(delimiter: str, decimal: str) -> bytes:
    header = delimiter.join(["t_us", "iq_cmd_mA", "motor_enc_cnt", "scale_pos_nm"])
    lines = ["# servo trace, axis X", header]
    for k in range(N):
        lines.append(delimiter.join([str(50 * k), f"{1.5 * math.sin(k):.4f}".replace(".", decimal),
                                     str(1000 + 3 * k), str(20 * k)]))  # fmt: skip
    return ("\n".join(lines) + "\n").encode("utf-8")


def _scope(tmp: Path, delimiter: str, layout: str, full_timestamp: bool = False) -> bytes:
    channels = [
        ScopeChannel("iq_cmd", 0.05, [f"{1.5 * math.sin(k):.4f}" for k in range(N)],
                     comment="Strom-Sollwert äöü"),
        ScopeChannel("motor_enc", 0.05, [str(1000 + 3 * k) for k in range(N)], data_type="INT64"),
        ScopeChannel("scale_pos", 0.05, [str(20 * k) for k in range(N)], data_type="INT64"),
        ScopeChannel("slow", 1.0, [str(k) for k in range(4)]),
    ]  # fmt: skip
    path = write_scope_export(tmp / "s.csv", channels, delimiter=delimiter, decimal=",",
                              layout=layout, eof=True, full_timestamp=full_timestamp)  # fmt: skip
    return path.read_bytes()


def _sinumerik(tmp: Path) -> bytes:
    k = np.arange(N)
    signals = [
        TraceSignal("f2", "iq_cmd", "Current setpoint", 0.002, np.round(np.sin(k / 5), 1)),
        TraceSignal("f5", "motor_enc", "Position actual value MS1", 0.002, 1000.0 + (k // 3)),
        TraceSignal("f7", "scale_pos", "Position actual value MS2", 0.004, 20.0 * (k[::2] // 2)),
    ]
    return write_sinumerik_trace(tmp / "t.xml", signals).read_bytes()


def _trace(n: int = N) -> Trace:
    k = np.arange(n)
    return Trace(time=k * 50e-6, current=np.sin(k / 9.0), motor_angle=k * 1e-4,
                 table_position=k * 1e-8, meta=TraceMeta(sample_period=50e-6))  # fmt: skip


def _parquet(tmp: Path, own: bool) -> bytes:
    path = tmp / "p.parquet"
    if own:
        save_trace(_trace(), path)
    else:
        pq.write_table(pa.table({"t_us": np.arange(N) * 50, "iq_cmd_mA": np.sin(np.arange(N)),
                                 "motor_enc_cnt": np.arange(N) * 3,
                                 "scale_pos_nm": np.arange(N) * 20}), path)  # fmt: skip
    return path.read_bytes()


def _tdms(tmp: Path) -> bytes:
    nptdms = pytest.importorskip("nptdms")
    props = {"wf_increment": 50e-6}
    path = tmp / "t.tdms"
    with nptdms.TdmsWriter(path) as writer:
        writer.write_segment([
            nptdms.ChannelObject("X", "iq_cmd", np.sin(np.arange(N)), properties=props),
            nptdms.ChannelObject("X", "motor_enc", np.arange(N) * 3.0, properties=props),
            nptdms.ChannelObject("X", "scale_pos", np.arange(N) * 20.0, properties=props),
        ])  # fmt: skip
    return path.read_bytes()


@pytest.fixture(scope="module")
def bases(tmp_path_factory: pytest.TempPathFactory) -> dict[str, tuple]:
    """Per base file: its bytes, its suffix, the mapping that reads it."""
    tmp = tmp_path_factory.mktemp("bases")
    own_csv = tmp / "own.csv"
    save_trace(_trace(), own_csv)
    return {
        "csv-comma": (_csv(",", "."), ".csv", CSV_MAPPING),
        "csv-semicolon-decimal-comma": (_csv(";", ","), ".csv", CSV_MAPPING),
        "csv-whitespace": (_csv("  ", "."), ".txt", CSV_MAPPING),
        "scope-sorted-tab": (_scope(tmp, "\t", "sorted"), ".csv", CHANNEL_MAPPING),
        "scope-default-semicolon": (_scope(tmp, ";", "default"), ".csv", CHANNEL_MAPPING),
        "scope-space": (_scope(tmp, " ", "sorted"), ".csv", CHANNEL_MAPPING),
        "scope-filetime": (_scope(tmp, ";", "sorted", True), ".csv", CHANNEL_MAPPING),
        "sinumerik": (_sinumerik(tmp), ".xml", CHANNEL_MAPPING),
        "cutforce-csv": (own_csv.read_bytes(), ".csv", None),
        "cutforce-parquet": (_parquet(tmp, True), ".parquet", None),
        "parquet": (_parquet(tmp, False), ".parquet", CSV_MAPPING),
        "tdms": (_tdms(tmp), ".tdms", CHANNEL_MAPPING),
    }


def _recode(data: bytes, how: str) -> bytes:
    text = data.decode("utf-8", errors="replace")
    if how == "utf-16":
        return text.encode("utf-16")  # with a BOM
    if how == "utf-16-le":
        return text.encode("utf-16-le")
    if how == "latin-1":
        return text.encode("latin-1", errors="replace")
    if how == "bom":
        return codecs.BOM_UTF8 + data
    if how == "crlf":
        return data.replace(b"\r\n", b"\n").replace(b"\n", b"\r\n")
    return data


BAD_NUMBERS = [b"1e308", b"-1e999", b"9" * 400, b"NaN", b"inf", b"-inf", b"", b"1,2,3", b"0x1F"]

mutation = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0.0, 1.0)),
    st.tuples(st.just("noise"), st.integers(0, 2000), st.binary(min_size=1, max_size=16)),
    st.tuples(st.just("recode"),
              st.sampled_from(["utf-16", "utf-16-le", "latin-1", "bom", "crlf"])),
    st.tuples(st.just("number"), st.integers(0, 10**6), st.sampled_from(BAD_NUMBERS)),
)


def _mutate(data: bytes, change: tuple) -> bytes:
    kind = change[0]
    if kind == "truncate":  # anywhere, also mid-record
        return data[: int(change[1] * len(data))]
    if kind == "noise":  # random bytes, mostly in the header
        at = change[1] % max(1, len(data))
        return data[:at] + change[2] + data[at + len(change[2]) :]
    if kind == "recode":
        return _recode(data, change[1])
    digits = [i for i in range(1, len(data) - 1) if data[i : i + 1].isdigit()]
    if not digits:
        return data
    at = digits[change[1] % len(digits)]
    start, end = at, at
    while start > 0 and data[start - 1 : start] in b"0123456789.-":
        start -= 1
    while end < len(data) and data[end : end + 1] in b"0123456789.":
        end += 1
    return data[:start] + change[2] + data[end:]


@pytest.mark.parametrize("base", [
    "csv-comma", "csv-semicolon-decimal-comma", "csv-whitespace", "scope-sorted-tab",
    "scope-default-semicolon", "scope-space", "scope-filetime", "sinumerik", "cutforce-csv",
    "cutforce-parquet", "parquet", "tdms",
])  # fmt: skip
@settings(derandomize=True, max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(changes=st.lists(mutation, min_size=1, max_size=3))
def test_damaged_files_end_in_data_or_one_line(
    tmp_path: Path, bases: dict, base: str, changes: list[tuple]
) -> None:
    data, suffix, mapping = bases[base]
    for change in changes:
        data = _mutate(data, change)
    path = tmp_path / f"fuzz{suffix}"
    path.write_bytes(data)
    for read in (
        lambda: read_file(path, mapping, resample="hold"),
        lambda: list(open_trace(path, mapping, chunk_size=7, resample="linear")),
        lambda: describe_file(path, chunk_size=5),
    ):
        try:
            read()
        except ValueError as exc:  # TraceFormatError is a ValueError
            message = str(exc)
            assert "\n" not in message, message
            assert message.startswith(str(path)), message


def test_undamaged_bases_read(bases: dict, tmp_path: Path) -> None:
    for name, (data, suffix, mapping) in bases.items():
        path = tmp_path / f"{name}{suffix}"
        path.write_bytes(data)
        assert len(read_file(path, mapping, resample="hold").trace) > 10, name
