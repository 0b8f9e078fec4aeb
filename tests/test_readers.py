"""CNC export readers: foreign names and units back to SI, located errors, ``cutforce inspect``.

A simulated cut is written out the way a CNC would log it (µs, mA, encoder counts as int64,
nm) as generic CSV, TwinCAT Scope CSV, SINUMERIK trace XML and TDMS, read back with a
``[signals]`` mapping and compared with the original within the unit quantization.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

from cutforce import Trace
from cutforce.cli import main
from cutforce.io import (
    SignalMapping,
    TraceFormatError,
    detect_format,
    load_signal_mapping,
    read_any,
    read_file,
    save_trace,
)
from cutforce.io.mapping import ColumnMap, signal_mapping_from_dict
from cutforce.io.validate import (
    BadValueError,
    ImplausibleSignalError,
    MissingColumnError,
    TimeBaseError,
    Where,
    parse_column,
    validate_trace,
)
from cutforce.simulation import simulate

COUNTS_PER_REV = 131072  # the preset's 17-bit motor encoder
RAD_PER_COUNT = 2.0 * math.pi / COUNTS_PER_REV
SAMPLE_PERIOD = 50e-6
MAPPING = SignalMapping(
    sample_period=SAMPLE_PERIOD,
    time=ColumnMap(column="t_us", scale=1e-6),
    current=ColumnMap(column="iq_cmd_mA", scale=1e-3),
    motor_angle=ColumnMap(column="motor_enc_cnt", scale=RAD_PER_COUNT),
    table_position=ColumnMap(column="scale_pos_nm", scale=1e-9),
    force=ColumnMap(column="fx_dyn_N"),
)
HEADER = ["t_us", "iq_cmd_mA", "motor_enc_cnt", "scale_pos_nm", "fx_dyn_N"]
CURRENT_QUANTUM = 1e-7  # A: the mA column is written with 4 decimals
MACHINE_TOML = f"""\
[drive]
torque_constant = 0.40
screw_lead = 0.010
current_loop_bandwidth = 4000.0

[signals]
sample_period = 50e-6
time = {{ column = "t_us", scale = 1e-6 }}
current = {{ column = "iq_cmd_mA", scale = 1e-3 }}
motor_angle = {{ column = "motor_enc_cnt", scale = {RAD_PER_COUNT!r} }}
table_position = {{ column = "scale_pos_nm", scale = 1e-9 }}
force = {{ column = "fx_dyn_N", scale = 1.0 }}
"""


# --------------------------------------------------------------------------------------------
# Fixtures: one simulated cut, logged in foreign units


@pytest.fixture(scope="module")
def original() -> Trace:
    return simulate("paper2016", "cut", spindle_speed=7000, duration=0.1).without_truth()


@pytest.fixture(scope="module")
def raw(original: Trace) -> dict[str, Any]:
    """The trace as a CNC logs it: integer µs, counts and nm; mA with 4 decimals."""
    return {
        "t_us": np.rint(original.time * 1e6).astype(np.int64),
        "iq_cmd_mA": [f"{1e3 * x:.4f}" for x in original.current],
        "motor_enc_cnt": np.rint(original.motor_angle / RAD_PER_COUNT).astype(np.int64),
        "scale_pos_nm": np.rint(original.table_position / 1e-9).astype(np.int64),
        "fx_dyn_N": [repr(float(x)) for x in original.force_measured],
    }


def text_rows(raw: dict[str, Any], decimal: str = ".") -> list[list[str]]:
    columns = [[str(v) for v in raw[name]] for name in HEADER]
    if decimal != ".":
        columns = [[c.replace(".", decimal) for c in col] for col in columns]
    return [list(row) for row in zip(*columns, strict=True)]


def write_csv(path: Path, raw: dict[str, Any], delimiter: str, decimal: str = ".") -> Path:
    lines = ["# servo trace exported from the CNC, axis X", "// units: us, mA, counts, nm, N"]
    lines.append(delimiter.join(HEADER))
    lines += [delimiter.join(row) for row in text_rows(raw, decimal)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


SCOPE_CHANNELS = [  # Name, SymbolName, Data-Type, Unit, raw key
    ("iq_cmd", "MAIN.fbAxisX.fIqCmd", "REAL64", "mA", "iq_cmd_mA"),
    ("motor_enc", "MAIN.fbAxisX.nMotorEnc", "INT64", "", "motor_enc_cnt"),
    ("scale_pos", "MAIN.fbAxisX.nScalePos", "INT64", "nm", "scale_pos_nm"),
    ("fx_dyn", "MAIN.fKistlerFx", "REAL64", "N", "fx_dyn_N"),
]
SCOPE_MAPPING = SignalMapping(
    sample_period=SAMPLE_PERIOD,
    current=ColumnMap(column="iq_cmd", scale=1e-3),
    motor_angle=ColumnMap(column="MAIN.fbAxisX.nMotorEnc", scale=RAD_PER_COUNT),  # SymbolName
    table_position=ColumnMap(column="scale_pos", scale=1e-9),
    force=ColumnMap(column="fx_dyn"),
)


def write_scope_csv(
    path: Path,
    raw: dict[str, Any],
    *,
    delimiter: str = ";",
    decimal: str = ",",
    grouped: bool = False,
    slow_last: bool = False,
    full_timestamp: bool = False,
) -> Path:
    """A TwinCAT 3 Scope View CSV export; per-channel time columns unless ``grouped``."""
    d = delimiter
    n = len(raw["t_us"])
    t_ms = [f"{k * 0.05:.2f}" for k in range(n)]
    t_slow = [f"{k * 0.1:.2f}" for k in range(n)]  # a channel sampled every 0.1 ms
    if full_timestamp:  # FILETIME: 100 ns ticks since 1601
        t_ms = [str(133598580000000000 + 500 * k) for k in range(n)]
    lines = [
        f"Name{d}cutforce test scope",
        f"File{d}C:\\TwinCAT\\3.1\\Boot\\Scope\\cut_x.tcscopex",
        f"StartTime{d}133598580000000000{d}Montag, 13. Mai 2024 09:00:00",
        f"EndTime{d}133598580137100000{d}Montag, 13. Mai 2024 09:00:01",
        "",
    ]
    keys = {
        "Name": [c[0] for c in SCOPE_CHANNELS],
        "SymbolComment": ["" for _ in SCOPE_CHANNELS],
        "Data-Type": [c[2] for c in SCOPE_CHANNELS],
        "SampleTime[ms]": [
            t.replace(".", decimal) for t in ["0.05"] * 3 + ["0.1" if slow_last else "0.05"]
        ],
        "VariableSize": ["8"] * 4,
        "SymbolBased": ["True"] * 4,
        "IndexGroup": ["16448"] * 4,
        "IndexOffset": ["0"] * 4,
        "SymbolName": [c[1] for c in SCOPE_CHANNELS],
        "NetID": ["5.1.204.160.1.1"] * 4,
        "Port": ["851"] * 4,
        "Offset": ["0"] * 4,
        "ScaleFactor": ["1"] * 4,
        "BitMask": ["0xFFFFFFFFFFFFFFFF"] * 4,
        "Unit": [c[3] for c in SCOPE_CHANNELS],
    }
    for key, values in keys.items():
        if grouped:
            lines.append(d.join([key, *values]))
        else:
            lines.append(d.join(cell for value in values for cell in (key, value)))
    lines.append("")
    columns = [[str(v).replace(".", decimal) for v in raw[c[4]]] for c in SCOPE_CHANNELS]
    times = [t.replace(".", decimal) for t in t_ms]
    slow = [t.replace(".", decimal) for t in t_slow]
    for k in range(n):
        if grouped:
            lines.append(d.join([times[k], *(col[k] for col in columns)]))
        else:
            clocks = [times[k]] * 3 + [slow[k] if slow_last else times[k]]
            lines.append(
                d.join(c for t, col in zip(clocks, columns, strict=True) for c in (t, col[k]))
            )
    lines.append("EOF")
    path.write_text("\r\n".join(lines) + "\r\n", encoding="utf-8")
    return path


SINUMERIK_SIGNALS = [  # key, name, description, unit, raw key
    ("1", "/Nck/ServoTrace/X1/CurrentSetpoint", "Current setpoint X1 (64 bit)", "mA", "iq_cmd_mA"),
    ("2", "/Nck/ServoTrace/X1/ActPosMeasSys1", "Encoder 1 raw X1", "counts", "motor_enc_cnt"),
    ("3", "/Nck/ServoTrace/X1/ActPosMeasSys2", "Encoder 2 raw X1", "nm", "scale_pos_nm"),
    ("4", "/Plc/DB100.DBD20", "Dynamometer Fx", "N", "fx_dyn_N"),
]
SINUMERIK_MAPPING = SignalMapping(
    sample_period=SAMPLE_PERIOD,
    current=ColumnMap(column="/Nck/ServoTrace/X1/CurrentSetpoint", scale=1e-3),
    motor_angle=ColumnMap(column="Encoder 1 raw X1", scale=RAD_PER_COUNT),  # by description
    table_position=ColumnMap(column="/Nck/ServoTrace/X1/ActPosMeasSys2", scale=1e-9),
    force=ColumnMap(column="Dynamometer Fx"),
)


def write_sinumerik_xml(path: Path, raw: dict[str, Any], time: np.ndarray) -> Path:
    lines = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        "<trace>",
        '  <traceCaptureSetup name="cut X1" samplingTime="0.00005"/>',
        "  <traceDisplaySetup>",
        "    <signals>",
        *(
            f'      <signal key="{k}" name="{n}" description="{d}"/>'
            for k, n, d, _, _ in SINUMERIK_SIGNALS
        ),
        "    </signals>",
        "  </traceDisplaySetup>",
        "  <traceData>",
        '    <dataFrame name="Trace 1" startTime="2024-05-13T09:00:00.000">',
        *(
            f'      <dataSignal key="{k}" name="{n}" description="{d}" unit="{u}"/>'
            for k, n, d, u, _ in SINUMERIK_SIGNALS
        ),
    ]
    columns = [[str(v) for v in raw[s[4]]] for s in SINUMERIK_SIGNALS]
    for i, t in enumerate(time):
        values = " ".join(f'f{j + 1}="{col[i]}"' for j, col in enumerate(columns))
        lines.append(f'      <rec time="{t:.6f}" {values}/>')
    lines += ["    </dataFrame>", "  </traceData>", "</trace>"]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def assert_matches(read: Trace, original: Trace, raw: dict[str, Any], path: Path) -> None:
    assert read.meta.source == str(path)
    assert read.meta.sample_period == SAMPLE_PERIOD
    assert len(read) == len(original)
    np.testing.assert_allclose(read.time, original.time, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        read.current, original.current, rtol=0, atol=CURRENT_QUANTUM / 2 + 1e-15
    )
    # Counts exact: one float64 multiplication of the int64 count, nothing lost on the way.
    counts, nm = raw["motor_enc_cnt"], raw["scale_pos_nm"]
    np.testing.assert_array_equal(read.motor_angle, counts.astype(np.float64) * RAD_PER_COUNT)
    np.testing.assert_array_equal(
        np.rint(read.motor_angle / RAD_PER_COUNT).astype(np.int64), counts
    )
    np.testing.assert_array_equal(read.table_position, nm.astype(np.float64) * 1e-9)
    np.testing.assert_allclose(
        read.motor_angle, original.motor_angle, rtol=0, atol=RAD_PER_COUNT / 2
    )
    np.testing.assert_allclose(read.table_position, original.table_position, rtol=0, atol=0.5e-9)
    np.testing.assert_array_equal(read.force_measured, original.force_measured)
    assert read.force_true is None


# --------------------------------------------------------------------------------------------
# Round trips


@pytest.mark.parametrize(
    ("delimiter", "decimal"),
    [(",", "."), (";", "."), (";", ","), ("\t", "."), ("\t", ","), ("  ", ".")],
    ids=["comma", "semicolon", "semicolon-decimal-comma", "tab", "tab-decimal-comma", "spaces"],
)
def test_generic_csv_round_trip(
    tmp_path: Path, original: Trace, raw: dict[str, Any], delimiter: str, decimal: str
) -> None:
    path = write_csv(tmp_path / "export.csv", raw, delimiter, decimal)
    assert detect_format(path) == "csv"
    result = read_file(path, MAPPING)
    assert_matches(result.trace, original, raw, path)
    assert result.format == "csv"
    assert result.columns["current"] == "iq_cmd_mA"
    assert result.trace.meta.extra["format"] == "csv"


def test_headerless_csv_maps_columns_by_number(tmp_path: Path, raw: dict[str, Any]) -> None:
    path = tmp_path / "noheader.txt"
    path.write_text("\n".join(",".join(r) for r in text_rows(raw)[:50]) + "\n", encoding="utf-8")
    numbered = {
        key: ColumnMap(column=str(HEADER.index(m.column) + 1), scale=m.scale)
        for key in ("time", "current", "motor_angle", "table_position")
        if (m := getattr(MAPPING, key)) is not None
    }
    trace = read_any(path, SignalMapping(**numbered))
    np.testing.assert_array_equal(trace.motor_angle, raw["motor_enc_cnt"][:50] * RAD_PER_COUNT)


def test_twincat_scope_round_trip(tmp_path: Path, original: Trace, raw: dict[str, Any]) -> None:
    path = write_scope_csv(tmp_path / "scope.csv", raw)
    assert detect_format(path) == "twincat-scope-csv"
    result = read_file(path, SCOPE_MAPPING)
    # Time from the ms time columns: within float rounding of the 2-decimal ms stamps.
    trace = result.trace
    np.testing.assert_allclose(trace.time, original.time, rtol=0, atol=1e-12)
    assert_matches(
        Trace(**{**trace.channels(), "time": original.time}, meta=trace.meta), original, raw, path
    )
    assert result.columns["motor_angle"] == "motor_enc"
    assert result.units["current"] == "mA"
    assert trace.meta.extra["scope"] == "cutforce test scope"


def test_twincat_scope_grouped_tab_decimal_point(tmp_path: Path, raw: dict[str, Any]) -> None:
    small = {k: v[:200] for k, v in raw.items()}
    path = write_scope_csv(tmp_path / "scope.txt", small, delimiter="\t", decimal=".", grouped=True)
    trace = read_any(path, SCOPE_MAPPING)
    np.testing.assert_array_equal(trace.table_position, small["scale_pos_nm"] * 1e-9)
    assert len(trace) == 200


def test_twincat_scope_full_timestamp(tmp_path: Path, raw: dict[str, Any]) -> None:
    small = {k: v[:200] for k, v in raw.items()}
    path = write_scope_csv(tmp_path / "ticks.csv", small, delimiter="\t", full_timestamp=True)
    result = read_file(path, SCOPE_MAPPING)
    np.testing.assert_allclose(result.trace.time, np.arange(200) * SAMPLE_PERIOD, atol=1e-15)
    assert result.units["time"] == "FILETIME"


def test_decimal_comma_found_below_the_first_rows(tmp_path: Path, raw: dict[str, Any]) -> None:
    small = {k: v[:300] for k, v in raw.items()}
    small["iq_cmd_mA"] = ["0"] * 200 + ["12.5"] * 100  # the first comma is on row 204
    small["fx_dyn_N"] = ["1"] * 300
    path = write_csv(tmp_path / "late.csv", small, ";", ",")
    trace = read_any(path, MAPPING.model_copy(update={"force": None}))
    assert trace.current[-1] == 12.5e-3


def test_twincat_scope_channels_on_different_clocks(tmp_path: Path, raw: dict[str, Any]) -> None:
    small = {k: v[:100] for k, v in raw.items()}
    path = write_scope_csv(tmp_path / "slow.csv", small, slow_last=True)
    with pytest.raises(
        TimeBaseError,
        match=r"slow\.csv: the mapped channels are sampled at different rates \(current "
        r"'iq_cmd' every 50 µs, .*force_measured 'fx_dyn' every 100 µs\): read them with "
        r"resample='hold' or 'linear' \(onto 50 µs\)$",
    ):
        read_any(path, SCOPE_MAPPING)
    no_force = SCOPE_MAPPING.model_copy(update={"force": None})
    assert read_any(path, no_force).force_measured is None


def test_twincat_scope_time_column_is_the_files_own(tmp_path: Path, raw: dict[str, Any]) -> None:
    small = {k: v[:50] for k, v in raw.items()}
    path = write_scope_csv(tmp_path / "scope.csv", small)
    mapping = SCOPE_MAPPING.model_copy(update={"time": ColumnMap(column="t_us")})
    with pytest.raises(MissingColumnError, match=r"own time axis: leave signals\.time out"):
        read_any(path, mapping)


def test_sinumerik_xml_round_trip(tmp_path: Path, original: Trace, raw: dict[str, Any]) -> None:
    path = write_sinumerik_xml(tmp_path / "trace_x1.xml", raw, original.time)
    assert detect_format(path) == "sinumerik-xml"
    result = read_file(path, SINUMERIK_MAPPING)
    assert_matches(result.trace, original, raw, path)
    assert result.columns["motor_angle"] == "/Nck/ServoTrace/X1/ActPosMeasSys1"
    assert result.units["table_position"] == "nm"


def test_sinumerik_xml_locates_bad_value_by_line(
    tmp_path: Path, raw: dict[str, Any], original: Trace
) -> None:
    small = {k: v[:30] for k, v in raw.items()}
    small["iq_cmd_mA"] = list(small["iq_cmd_mA"])
    small["iq_cmd_mA"][9] = "NaN"
    path = write_sinumerik_xml(tmp_path / "t.xml", small, original.time[:30])
    # 17 lines before the first <rec>, so the 10th <rec> is on line 27.
    with pytest.raises(
        BadValueError,
        match=r"t\.xml: NaN in column '/Nck/ServoTrace/X1/"
        r"CurrentSetpoint' at line 27",
    ):
        read_any(path, SINUMERIK_MAPPING)


def test_tdms_round_trip(tmp_path: Path, original: Trace, raw: dict[str, Any]) -> None:
    nptdms = pytest.importorskip("nptdms")
    path = tmp_path / "servo.tdms"
    props = {"wf_increment": SAMPLE_PERIOD, "wf_start_offset": 0.0}
    channels = [
        nptdms.ChannelObject(
            "X1",
            "iq_cmd",
            np.array([float(c) for c in raw["iq_cmd_mA"]]),
            properties={**props, "unit_string": "mA"},
        ),
        nptdms.ChannelObject("X1", "motor_enc", raw["motor_enc_cnt"], properties=props),
        nptdms.ChannelObject("X1", "scale_pos", raw["scale_pos_nm"], properties=props),
        nptdms.ChannelObject("Kistler", "Fx", original.force_measured, properties=props),
    ]
    with nptdms.TdmsWriter(path) as writer:
        writer.write_segment(channels)
    assert detect_format(path) == "tdms"
    mapping = SignalMapping(
        sample_period=SAMPLE_PERIOD,
        current=ColumnMap(column="iq_cmd", scale=1e-3),
        motor_angle=ColumnMap(column="motor_enc", scale=RAD_PER_COUNT),
        table_position=ColumnMap(column="X1/scale_pos", scale=1e-9),  # group/channel works too
        force=ColumnMap(column="Fx"),
    )
    result = read_file(path, mapping)
    assert_matches(result.trace, original, raw, path)
    assert result.units["current"] == "mA"


def test_foreign_parquet_keeps_int64_counts(
    tmp_path: Path, original: Trace, raw: dict[str, Any]
) -> None:
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    table = pa.table(
        {
            "t_us": raw["t_us"],
            "iq_cmd_mA": np.array([float(c) for c in raw["iq_cmd_mA"]]),
            "motor_enc_cnt": raw["motor_enc_cnt"],
            "scale_pos_nm": raw["scale_pos_nm"],
            "fx_dyn_N": original.force_measured,
            "status": ["ok"] * len(original),  # a text column nobody maps
        }
    )
    path = tmp_path / "logger.parquet"
    pq.write_table(table, path)
    assert detect_format(path) == "parquet"
    assert_matches(read_any(path, MAPPING), original, raw, path)


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_own_trace_files_without_mapping(tmp_path: Path, original: Trace, suffix: str) -> None:
    path = save_trace(original, tmp_path / f"cut{suffix}")
    result = read_file(path)
    assert result.format == f"cutforce-{suffix[1:]}"
    np.testing.assert_array_equal(result.trace.current, original.current)
    assert result.trace.meta.spindle_speed == original.meta.spindle_speed
    # A machine file's sample period is still checked.
    with pytest.raises(
        TimeBaseError, match=r"sampled every 50 µs .* signals\.sample_period is 62\.5 µs"
    ):
        read_any(path, SignalMapping(sample_period=62.5e-6))


def test_canonical_csv_needs_no_mapping(tmp_path: Path, original: Trace) -> None:
    part = original.slice(0, 100)
    path = tmp_path / "si.csv"
    rows = [",".join(part.channels())] + [
        ",".join(repr(float(v)) for v in row)
        for row in np.column_stack(list(part.channels().values()))
    ]
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")
    trace = read_any(path)
    np.testing.assert_array_equal(trace.table_position, part.table_position)
    assert trace.meta.sample_period == pytest.approx(SAMPLE_PERIOD, rel=1e-9)


# --------------------------------------------------------------------------------------------
# Integer resolution


def test_counts_beyond_2_24_stay_exact(tmp_path: Path) -> None:
    # A 2^20-count/rev encoder after 10^5 revolutions: counts ~1e11, far beyond float32.
    scale = 2.0 * math.pi / 2**20
    n = 400
    counts = 2**20 * 10**5 + np.arange(n, dtype=np.int64) * 3 + (np.arange(n) % 2)
    assert np.any(counts.astype(np.float32).astype(np.int64) != counts)  # float32 would lose them
    lines = ["t_us,iq_cmd_mA,motor_enc_cnt,scale_pos_nm"]
    lines += [f"{50 * k},1.5,{c},{1000 + k}" for k, c in enumerate(counts)]
    path = tmp_path / "big.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    trace = read_any(
        path,
        MAPPING.model_copy(
            update={"force": None, "motor_angle": ColumnMap(column="motor_enc_cnt", scale=scale)}
        ),
    )
    np.testing.assert_array_equal(trace.motor_angle, counts.astype(np.float64) * scale)
    np.testing.assert_array_equal(np.rint(trace.motor_angle / scale).astype(np.int64), counts)


def test_integer_cells_parse_exactly_up_to_int64() -> None:
    cells = [str(2**53 - 1), str(2**53 + 1), str(-(2**62) - 1), "0"]
    values = parse_column(Where("x.csv"), "enc", cells)
    assert values.dtype == np.int64
    assert values.tolist() == [2**53 - 1, 2**53 + 1, -(2**62) - 1, 0]  # float64 would round 2^53+1
    assert float(ColumnMap(column="enc", scale=1.0).to_si(values)[0]) == 2**53 - 1


def test_offset_is_added_after_scaling(tmp_path: Path, raw: dict[str, Any]) -> None:
    path = write_csv(tmp_path / "e.csv", {k: v[:40] for k, v in raw.items()}, ",")
    moved = MAPPING.model_copy(
        update={"table_position": ColumnMap(column="scale_pos_nm", scale=1e-9, offset=-0.25)}
    )
    trace = read_any(path, moved)
    np.testing.assert_array_equal(trace.table_position, raw["scale_pos_nm"][:40] * 1e-9 - 0.25)


# --------------------------------------------------------------------------------------------
# Located errors


@pytest.fixture
def small_rows(raw: dict[str, Any]) -> list[list[str]]:
    """300 samples from the constant-feed part (the table moves)."""
    return text_rows(raw)[2000:2300]


def write_rows(path: Path, rows: list[list[str]]) -> Path:
    # Two comment lines and the header: data row k (0-based) is on line k + 4.
    lines = ["# axis X", "// exported", ",".join(HEADER)] + [",".join(r) for r in rows]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def corrupt(rows: list[list[str]], row: int, column: str, value: str) -> list[list[str]]:
    out = [list(r) for r in rows]
    out[row][HEADER.index(column)] = value
    return out


def test_small_clean_file_reads(tmp_path: Path, small_rows: list[list[str]]) -> None:
    assert len(read_any(write_rows(tmp_path / "ok.csv", small_rows), MAPPING)) == 300


@pytest.mark.parametrize(
    ("edit", "error", "pattern"),
    [
        (("iq_cmd_mA", "nan"), BadValueError, r"NaN in column 'iq_cmd_mA' at row 61"),
        (("scale_pos_nm", ""), BadValueError, r"empty cell in column 'scale_pos_nm' at row 61"),
        (
            ("fx_dyn_N", "n/a"),
            BadValueError,
            r"'n/a' is not a number \(column 'fx_dyn_N', row 61\)",
        ),
        (
            ("iq_cmd_mA", "2.5e6"),
            ImplausibleSignalError,
            r"current of 2500 A at row 61 \(column 'iq_cmd_mA'\) exceeds 1000 A: "
            r"check signals\.current\.scale",
        ),
    ],
    ids=["nan", "empty", "text", "kiloampere"],
)
def test_bad_cells_are_located(
    tmp_path: Path, small_rows: list[list[str]], edit: tuple[str, str], error: type, pattern: str
) -> None:
    path = write_rows(tmp_path / "bad.csv", corrupt(small_rows, 57, *edit))
    with pytest.raises(error, match=r"bad\.csv: " + pattern):
        read_any(path, MAPPING)


def test_position_jump_beyond_stroke(tmp_path: Path, small_rows: list[list[str]]) -> None:
    glitch = str(int(small_rows[100][3]) + 3 * 10**9)  # +3 m in one sample
    path = write_rows(tmp_path / "jump.csv", corrupt(small_rows, 100, "scale_pos_nm", glitch))
    with pytest.raises(
        ImplausibleSignalError,
        match=r"jump\.csv: the table travels 3\.0\d* m by "
        r"row 104 \(column 'scale_pos_nm'\), more than a plausible stroke of 2 m",
    ):
        read_any(path, MAPPING)


def test_position_scale_off_by_1000(tmp_path: Path, raw: dict[str, Any]) -> None:
    path = write_csv(tmp_path / "um.csv", raw, ",")
    wrong = MAPPING.model_copy(
        update={"table_position": ColumnMap(column="scale_pos_nm", scale=1e-6)}
    )
    with pytest.raises(
        ImplausibleSignalError,
        match=r"um\.csv: the table travels 2\.0\d* m by row "
        r"\d+ .*check signals\.table_position\.scale",
    ):
        read_any(path, wrong)


def test_motor_angle_in_counts_not_radians(tmp_path: Path, small_rows: list[list[str]]) -> None:
    path = write_rows(tmp_path / "cnt.csv", small_rows)
    wrong = MAPPING.model_copy(update={"motor_angle": ColumnMap(column="motor_enc_cnt")})
    with pytest.raises(
        ImplausibleSignalError,
        match=r"cnt\.csv: the motor angle steps -?\d+ rad at "
        r"row \d+ \(column 'motor_enc_cnt'\), .* min\^-1 > 20000 min\^-1",
    ):
        read_any(path, wrong)


@pytest.mark.parametrize(
    ("factor", "slope"),
    [(10.0, r"0\.1"), (-1.0, r"-1"), (0.5, r"2")],
    ids=["scale-typo", "reversed", "wrong-lead"],
)
def test_encoders_that_disagree_with_the_screw_lead_are_refused(
    tmp_path: Path, raw: dict[str, Any], factor: float, slope: str
) -> None:
    path = write_csv(tmp_path / "enc.csv", raw, ",")
    lead = 0.005  # the paper2016 preset's, which logged this cut
    trace = read_any(path, MAPPING, screw_lead=lead)  # the right scales agree
    assert np.ptp(trace.table_position) > 0.1e-3  # enough travel to be judged
    wrong = MAPPING.model_copy(
        update={"motor_angle": ColumnMap(column="motor_enc_cnt", scale=factor * RAD_PER_COUNT)}
    )
    with pytest.raises(
        ImplausibleSignalError,
        match=rf"enc\.csv: the table \(column 'scale_pos_nm'\) moved {slope}\d* times what the"
        r" motor angle \(column 'motor_enc_cnt'\) times the screw lead 5 mm/rev says, up to"
        r" row \d+; .*check signals\.motor_angle\.scale",
    ):
        read_any(path, wrong, screw_lead=lead)
    read_any(path, wrong)  # without the lead the encoders are not compared


def test_encoder_wrap_is_refused(tmp_path: Path, small_rows: list[list[str]]) -> None:
    rows = [list(r) for r in small_rows]
    for r in rows[150:]:
        r[2] = str(int(r[2]) - COUNTS_PER_REV)  # a single-turn count wrapping
    with pytest.raises(ImplausibleSignalError, match=r"steps -6\.28\d* rad at row 154 .*wrapping"):
        read_any(write_rows(tmp_path / "wrap.csv", rows), MAPPING)


def test_time_going_backwards(tmp_path: Path, small_rows: list[list[str]]) -> None:
    rows = [list(r) for r in small_rows]
    rows[80][0], rows[81][0] = rows[81][0], rows[80][0]
    with pytest.raises(
        TimeBaseError,
        match=r"back\.csv: time \(column 't_us'\) does not increase "
        r"at row 85",
    ):
        read_any(write_rows(tmp_path / "back.csv", rows), MAPPING)


def test_irregular_time_step(tmp_path: Path, small_rows: list[list[str]]) -> None:
    rows = corrupt(small_rows, 120, "t_us", str(int(small_rows[120][0]) + 13))
    with pytest.raises(
        TimeBaseError,
        match=r"irr\.csv: irregular time step at row 124 "
        r"\(column 't_us'\): 63 µs after a sample period of 50 µs",
    ):
        read_any(write_rows(tmp_path / "irr.csv", rows), MAPPING)


def test_gap_is_located_and_sized(tmp_path: Path, small_rows: list[list[str]]) -> None:
    rows = small_rows[:200] + small_rows[203:250] + small_rows[251:]
    path = write_rows(tmp_path / "gap.csv", rows)
    with pytest.raises(
        TimeBaseError,
        match=r"gap\.csv: gap in time \(column 't_us'\) before row "
        r"204: 3 sample\(s\) missing \(150 µs\)$",
    ):
        read_any(path, MAPPING)
    result = read_file(path, MAPPING, allow_gaps=True)
    assert [(g.row, g.missing) for g in result.time_base.gaps] == [("row 204", 3), ("row 251", 1)]


def test_sample_period_differs_from_machine_file(
    tmp_path: Path, small_rows: list[list[str]]
) -> None:
    path = write_rows(tmp_path / "period.csv", small_rows)
    with pytest.raises(
        TimeBaseError,
        match=r"period\.csv: the trace is sampled every 50 µs "
        r"\(column 't_us'\) but signals\.sample_period is 100 µs",
    ):
        read_any(path, MAPPING.model_copy(update={"sample_period": 100e-6}))


def test_sample_period_alone_makes_the_time(tmp_path: Path, small_rows: list[list[str]]) -> None:
    path = write_rows(tmp_path / "notime.csv", small_rows)
    trace = read_any(path, MAPPING.model_copy(update={"time": None}))
    np.testing.assert_array_equal(trace.time, np.arange(300) * SAMPLE_PERIOD)


def test_misnamed_column_lists_the_present_ones(
    tmp_path: Path, small_rows: list[list[str]]
) -> None:
    path = write_rows(tmp_path / "names.csv", small_rows)
    wrong = MAPPING.model_copy(update={"current": ColumnMap(column="IQ_CMD_MA", scale=1e-3)})
    with pytest.raises(
        MissingColumnError,
        match=r"names\.csv: column 'IQ_CMD_MA' of signals\.current"
        r" not found \(did you mean 'iq_cmd_mA'\?\); present: 't_us', 'iq_cmd_mA', "
        r"'motor_enc_cnt', 'scale_pos_nm', 'fx_dyn_N'",
    ):
        read_any(path, wrong)


def test_foreign_columns_without_mapping(tmp_path: Path, small_rows: list[list[str]]) -> None:
    path = write_rows(tmp_path / "raw.csv", small_rows)
    with pytest.raises(
        MissingColumnError, match=r"raw\.csv: no column for current: .*present: 't_us'"
    ):
        read_any(path)


def test_row_with_missing_cells(tmp_path: Path, small_rows: list[list[str]]) -> None:
    rows = [list(r) for r in small_rows]
    del rows[10][4]
    with pytest.raises(TraceFormatError, match=r"short\.csv: row 14 has 4 cells, the header has 5"):
        read_any(write_rows(tmp_path / "short.csv", rows), MAPPING)


@pytest.mark.parametrize(
    ("name", "content", "pattern"),
    [
        ("plot.csv", b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(64), r"this is a PNG image"),
        ("dump.csv", bytes(range(256)) * 4, r"binary file of unknown type"),
        ("book.csv", b"PK\x03\x04" + bytes(40), r"ZIP archive"),
        ("empty.csv", b"", r"the file is empty"),
        ("fake.parquet", b"t,current\n0,1\n", r"not a Parquet file"),
        ("fake.tdms", b"hello", r"not a TDMS file"),
        ("other.xml", b'<?xml version="1.0"?><config><a/></config>', r"not a SINUMERIK trace"),
        ("broken.xml", b"<trace>\n<traceData>\n<dataFrame>\n</trace>", r"invalid XML at line 4"),
        ("words.csv", b"just one line of prose\n", r"a header but no data rows"),
        ("prose.txt", b"hello\nwide world\nfoo bar baz\n", r"cannot tell the delimiter"),
    ],
)
def test_wrong_type_files(tmp_path: Path, name: str, content: bytes, pattern: str) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(TraceFormatError, match=re.escape(str(path)) + ": .*" + pattern):
        read_any(path, MAPPING)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(TraceFormatError, match=r"nothing\.csv: no such file"):
        read_any(tmp_path / "nothing.csv")
    with pytest.raises(TraceFormatError, match=r"not a regular file"):
        read_any(tmp_path)


def test_errors_are_value_errors_on_one_line(tmp_path: Path, small_rows: list[list[str]]) -> None:
    path = write_rows(tmp_path / "bad.csv", corrupt(small_rows, 5, "iq_cmd_mA", ""))
    with pytest.raises(ValueError, match=r"bad\.csv") as info:
        read_any(path, MAPPING)
    assert "\n" not in str(info.value)


def test_validate_trace_names_samples(original: Trace) -> None:
    part = original.slice(0, 50)
    current = part.current.copy()
    current[7] = np.nan
    bad = Trace(**{**part.channels(), "current": current}, meta=part.meta)
    with pytest.raises(BadValueError, match=r"trace: NaN in column 'current' at sample 8"):
        validate_trace(bad)
    assert validate_trace(part).sample_period == pytest.approx(SAMPLE_PERIOD)


# --------------------------------------------------------------------------------------------
# The [signals] table


def test_load_signal_mapping(tmp_path: Path) -> None:
    path = tmp_path / "machine.toml"
    path.write_text(MACHINE_TOML, encoding="utf-8")
    assert load_signal_mapping(path) == MAPPING
    bare = tmp_path / "bare.toml"
    bare.write_text("[drive]\ntorque_constant = 0.4\n", encoding="utf-8")
    assert load_signal_mapping(bare) == SignalMapping()


def test_column_shorthand() -> None:
    mapping = signal_mapping_from_dict({"current": "iq"})
    assert mapping.current == ColumnMap(column="iq", scale=1.0, offset=0.0)


@pytest.mark.parametrize(
    ("toml", "pattern"),
    [
        ("[signals]\ncurent = 'iq'\n", r"signals\.curent: unknown key"),
        (
            "[signals]\ncurrent = { column = 'iq', scale = 0 }\n",
            r"signals\.current\.scale: scale must not be zero",
        ),
        (
            "[signals]\ncurrent = { scale = 1e-3 }\n",
            r"signals\.current\.column: required key is missing",
        ),
        (
            "[signals]\ncurrent = { column = 'iq', unit = 'mA' }\n",
            r"signals\.current\.unit: unknown key",
        ),
        ("[signals]\nsample_period = -1.0\n", r"signals\.sample_period: .*greater than 0"),
        ("[signals]\nsample_period = 'fast'\n", r"signals\.sample_period: "),
        ("signals = 3\n", r"signals: must be a table"),
        ("[signals\n", r"invalid TOML"),
    ],
)
def test_signal_mapping_errors_name_file_and_key(tmp_path: Path, toml: str, pattern: str) -> None:
    path = tmp_path / "m.toml"
    path.write_text(toml, encoding="utf-8")
    with pytest.raises(ValueError, match=r"m\.toml: " + pattern):
        load_signal_mapping(path)


def test_missing_machine_file(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"nope\.toml: machine file not found"):
        load_signal_mapping(tmp_path / "nope.toml")


# --------------------------------------------------------------------------------------------
# cutforce inspect


def invoke(*args: str) -> Any:
    return CliRunner().invoke(main, list(args), env={"COLUMNS": "200"})


def test_inspect_generic_csv(tmp_path: Path, raw: dict[str, Any]) -> None:
    machine = tmp_path / "machine.toml"
    machine.write_text(MACHINE_TOML, encoding="utf-8")
    small = {k: v[:1000] for k, v in raw.items()}
    path = write_csv(tmp_path / "export.csv", small, ";", ",")
    result = invoke("inspect", str(path), "--machine", str(machine))
    assert result.exit_code == 0, result.output
    out = result.stdout
    for name, unit, column in [
        ("current", "A", "iq_cmd_mA"),
        ("motor_angle", "rad", "motor_enc_cnt"),
        ("table_position", "m", "scale_pos_nm"),
        ("force_measured", "N", "fx_dyn_N"),
        ("time", "s", "t_us"),
    ]:
        assert re.search(rf"{name}\s+│\s+{unit}\s+│\s+{column}", out), name
    assert re.search(r"format\s+│\s+csv", out)
    assert re.search(r"samples\s+│\s+1000", out)
    assert re.search(r"sample period\s+│\s+50 µs \(20000 Hz\)", out)
    assert re.search(r"duration\s+│\s+0\.04995 s", out)
    assert re.search(r"gaps\s+│\s+none", out)


def test_inspect_reports_gaps_and_format(tmp_path: Path, raw: dict[str, Any]) -> None:
    small = {k: v[:300] for k, v in raw.items()}
    path = write_scope_csv(tmp_path / "scope.csv", small)
    lines = path.read_bytes().decode("utf-8").split("\r\n")
    first_data = next(i for i, line in enumerate(lines) if line.startswith("0,00;"))
    del lines[first_data + 100 : first_data + 102]
    path.write_text("\r\n".join(lines), encoding="utf-8")
    machine = tmp_path / "scope.toml"
    machine.write_text(
        "[signals]\nsample_period = 50e-6\ncurrent = { column = 'iq_cmd', scale = 1e-3 }\n"
        f"motor_angle = {{ column = 'motor_enc', scale = {RAD_PER_COUNT!r} }}\n"
        "table_position = { column = 'scale_pos', scale = 1e-9 }\n",
        encoding="utf-8",
    )
    result = invoke("inspect", str(path), "--machine", str(machine))
    assert result.exit_code == 0, result.output
    assert re.search(r"format\s+│\s+twincat-scope-csv", result.stdout)
    assert re.search(r"gaps\s+│\s+1 \(2 samples missing\)", result.stdout)
    assert re.search(rf"before row {first_data + 101}: 2 missing \(100 µs\)", result.stdout)
    assert re.search(r"current\s+│\s+A\s+│\s+iq_cmd \[mA\]", result.stdout)


def test_inspect_own_trace_without_machine(tmp_path: Path, original: Trace) -> None:
    path = save_trace(original.slice(0, 500), tmp_path / "cut.parquet")
    result = invoke("inspect", str(path))
    assert result.exit_code == 0, result.output
    assert re.search(r"format\s+│\s+cutforce-parquet", result.stdout)
    assert re.search(r"samples\s+│\s+500", result.stdout)


@pytest.mark.parametrize("kind", ["png", "nan", "machine"])
def test_inspect_bad_input_is_one_error_line(
    tmp_path: Path, small_rows: list[list[str]], kind: str
) -> None:
    machine = tmp_path / "machine.toml"
    machine.write_text(MACHINE_TOML, encoding="utf-8")
    if kind == "png":
        path = tmp_path / "plot.csv"
        path.write_bytes(b"\x89PNG\r\n\x1a\n" + bytes(32))
        expected = r"plot\.csv: this is a PNG image"
    elif kind == "nan":
        path = write_rows(tmp_path / "nan.csv", corrupt(small_rows, 3, "scale_pos_nm", "NaN"))
        expected = r"nan\.csv: NaN in column 'scale_pos_nm' at row 7"
    else:
        path = write_rows(tmp_path / "ok.csv", small_rows)
        machine.write_text("[signals]\ncurrent = { column = 'iq', scale = 0 }\n", encoding="utf-8")
        expected = r"machine\.toml: signals\.current\.scale: scale must not be zero"
    result = invoke("inspect", str(path), "--machine", str(machine))
    assert result.exit_code == 1
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert re.match(r"error: .*" + expected, lines[0])
