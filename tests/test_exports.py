"""Vendor exports as the controls write them: TwinCAT Scope (every exporter setting, genuine
files), SINUMERIK sparse multi-rate traces; channels on their own clocks, resampling, vendor
metadata, and chunked reads equal to batch reads bit for bit.

Genuine TwinCAT Scope exports: the BSD-3 test files of ``CagtayFabry/pytcs``
(``tests/data/tc3_scope_3_4_3145_3-*.csv``, exported by Beckhoff's tool from one recording
with each exporter setting). They are not part of this repository; the tests that read them
run where they are found: in ``$CUTFORCE_GENUINE_DATA``, ``tests/data/twincat`` or
``../shared/data/twincat`` beside the repository. Everything else is tested on files written
by :mod:`tests.exports` in the same layouts.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np
import pytest
from exports import ScopeChannel, TraceSignal, write_scope_export, write_sinumerik_trace

from cutforce.io import SignalMapping, TraceFormatError, read_file
from cutforce.io.errors import MissingColumnError, TimeBaseError
from cutforce.io.formats import detect_format, open_source
from cutforce.io.mapping import ColumnMap
from cutforce.io.readers import open_trace

GENUINE_FILES = [
    "ContainEOF_true", "DecimalMark_,", "ExcludeDoubleTimestamp_false-SortChannels_false",
    "ExcludeDoubleTimestamp_false-SortChannels_true",
    "ExcludeDoubleTimestamp_true-SortChannels_false", "Seperator_1", "Seperator_2",
    "Seperator_3", "Seperator_4", "default",
]  # fmt: skip


def _genuine_dir() -> Path | None:
    here = Path(__file__).resolve().parent
    candidates = [os.environ.get("CUTFORCE_GENUINE_DATA", ""), here / "data" / "twincat",
                  here.parent.parent / "shared" / "data" / "twincat"]  # fmt: skip
    for candidate in candidates:
        if candidate and Path(candidate, "tc3_scope_3_4_3145_3-default.csv").is_file():
            return Path(candidate)
    return None


GENUINE = _genuine_dir()
needs_genuine = pytest.mark.skipif(GENUINE is None, reason="genuine pytcs exports not present")


def read_channels(path: Path, chunk_size: int | None = None) -> dict[str, tuple]:
    source = open_source(path)
    names = list(source.channels)
    out: dict[str, list] = {n: [[], []] for n in names}
    for piece in source.pieces(names, chunk_size):
        for name, part in piece.items():
            out[name][0].append(part.time)
            out[name][1].append(part.values)
    return {n: (np.concatenate(t), np.concatenate(v)) for n, (t, v) in out.items()}


# --------------------------------------------------------------------------------------------
# Genuine TwinCAT Scope exports (pytcs test files)


@needs_genuine
@pytest.mark.parametrize("setting", GENUINE_FILES)
def test_genuine_scope_export_reads_with_every_setting(setting: str) -> None:
    assert GENUINE is not None
    path = GENUINE / f"tc3_scope_3_4_3145_3-{setting}.csv"
    assert detect_format(path) == "twincat-scope-csv"
    source = open_source(path)
    # pytcs documents: start 2022-05-02T13:56:24.376 UTC, run time 0.999 s, 21 channels.
    assert source.meta["start_time"] == "2022-05-02T13:56:24.376000+00:00"
    assert source.meta["end_filetime"] - source.meta["start_filetime"] == 9_990_000
    assert source.meta["start_time_text"].startswith("Montag, 2. Mai 2022")
    assert len(source.channels) == 21
    channels = read_channels(path, chunk_size=333)
    lengths = {0.0002: 4996, 0.001: 1000, 0.005: 201}
    for name, (time, values) in channels.items():
        period = source.channels[name].stated_period
        assert period in lengths, name
        assert len(time) == len(values) == lengths[period], name
        np.testing.assert_allclose(np.diff(time), period, rtol=1e-9, atol=1e-12)
    if setting == "Seperator_1":  # space: the 1 ms group's names hold spaces
        assert "column 4" in channels
        assert source.warnings
        return
    reference = read_channels(GENUINE / "tc3_scope_3_4_3145_3-ContainEOF_true.csv")
    unscaled = {"func_scaled", "func_scaled_int", "func_units_scaled"}  # "default": ScaleValues off
    for name, (time, values) in channels.items():
        if setting == "default" and name in unscaled:
            continue
        np.testing.assert_array_equal(time, reference[name][0], err_msg=name)
        np.testing.assert_array_equal(values, reference[name][1], err_msg=name)
    assert {"test space", "test space (1)", "test_special([{äöü!?ß$²}])"} <= set(channels)


@needs_genuine
def test_genuine_scope_values_as_pytcs_documents_them() -> None:
    assert GENUINE is not None
    path = GENUINE / "tc3_scope_3_4_3145_3-ExcludeDoubleTimestamp_false-SortChannels_true.csv"
    source = open_source(path)
    scaled = source.channels["func_units_scaled"]
    assert (scaled.unit, scaled.stated_period, scaled.data_type) == ("dV", 0.001, "REAL32")
    assert scaled.vendor["Unit ScaleFactor"] == "-10"
    assert scaled.vendor["Unit"] == "dV (Voltage)"
    channels = read_channels(path)
    time, values = channels["func_units_scaled"]
    np.testing.assert_allclose(time[[0, 1, 2, -1]], [0.0, 0.001, 0.002, 0.999])
    np.testing.assert_array_equal(values[:3], [10.0, 0.0, -10.0])
    np.testing.assert_array_equal(values[-3:], [-9960.0, -9970.0, -9980.0])
    np.testing.assert_array_equal(channels["var_REAL64"][1], np.arange(1000.0))
    assert channels["func_freesample"][0][0] == pytest.approx(-0.003)  # starts 3 ms early
    # Mapped onto a trace: the 0.2 ms channel with 1 ms ones needs resampling.
    mapping = SignalMapping(
        current="func_OS", motor_angle=ColumnMap(column="var_INT32", scale=1e-3),
        table_position=ColumnMap(column="var_INT16", scale=1e-6),
    )  # fmt: skip
    with pytest.raises(TimeBaseError, match=r"current 'func_OS' every 200 µs, motor_angle"):
        read_file(path, mapping)
    result = read_file(path, mapping, resample="hold")
    assert result.time_base.sample_period == pytest.approx(2e-4)
    assert result.provenance["resample"]["periods"]["motor_angle"] == pytest.approx(1e-3)


# --------------------------------------------------------------------------------------------
# Generated Scope exports: every setting, checked against the data written


def scope_channels(n: int = 1000) -> list[ScopeChannel]:
    rng = np.random.default_rng(3)
    k = np.arange(5 * n)
    return [
        ScopeChannel("iq_cmd", 0.2, [f"{v:.4f}" for v in 3.0 * np.sin(k / 40.0)],
                     symbol="MAIN.fbX.fIqCmd", comment="Strom-Sollwert", unit="A (Current)"),
        ScopeChannel("motor_enc", 1.0, [str(v) for v in 1000 + np.cumsum(rng.integers(0, 9, n))],
                     data_type="INT64", symbol="MAIN.fbX.nMotorEnc"),
        ScopeChannel("test space", 1.0, [str(v) for v in np.arange(n)], symbol="MAIN.var_REAL"),
        ScopeChannel("test_special([{äöü!?ß$²}])", 1.0, [f"{v:.2f}" for v in np.arange(n) / 3],
                     symbol="MAIN.var_REAL"),
        ScopeChannel("scale_pos", 1.0, [str(v) for v in 5000 + np.arange(n) * 7],
                     data_type="INT64", symbol="MAIN.fbX.nScalePos", unit="nm (Length)"),
        ScopeChannel("test space (1)", 1.0, [str(-v) for v in np.arange(n)],
                     symbol="MAIN.var_REAL"),
        ScopeChannel("fx", 5.0, [f"{v:.3f}" for v in np.linspace(0, 50, n // 5 + 1)],
                     start_ms=-3.0, symbol="MAIN.fKistlerFx", unit="N (Force)"),
    ]  # fmt: skip


SETTINGS = [
    (d, dec, layout)
    for d in ["\t", ";", ",", " ", ":"]
    for dec in [".", ","]
    for layout in ["sorted", "default"]
    if not (d == "," and dec == ",")
]


@pytest.mark.parametrize(("delimiter", "decimal", "layout"), SETTINGS)
def test_generated_scope_export_every_setting(
    tmp_path: Path, delimiter: str, decimal: str, layout: str
) -> None:
    channels = scope_channels(300)
    eof = decimal == ","
    path = write_scope_export(
        tmp_path / "scope.csv", channels, delimiter=delimiter, decimal=decimal, layout=layout,
        eof=eof, newline="\r\n" if delimiter == ";" else "\n",
    )  # fmt: skip
    assert detect_format(path) == "twincat-scope-csv"
    source = open_source(path)
    assert source.meta["start_time"] == "2022-05-02T13:56:24.376000+00:00"
    read = read_channels(path, chunk_size=101)
    hidden = delimiter == " " and layout == "sorted"  # names with spaces in a shared group
    names = [c.name for c in channels]
    if hidden:
        assert source.warnings
        assert "test space" not in read
    else:
        assert list(read) == names
    for index, channel in enumerate(channels):
        name = list(read)[index]
        time, values = read[name]
        expected = (channel.start_ms + np.arange(len(channel.values)) * channel.sample_time_ms)
        np.testing.assert_allclose(time, expected * 1e-3, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(values, np.array(channel.values, dtype=float))
        assert source.channels[name].stated_period == pytest.approx(channel.sample_time_ms * 1e-3)
    if not hidden:
        assert source.channels["iq_cmd"].unit == "A"
        assert source.channels["iq_cmd"].description == "Strom-Sollwert"


def test_scope_full_timestamp_and_latin1(tmp_path: Path) -> None:
    channels = scope_channels(200)
    path = write_scope_export(tmp_path / "ticks.csv", channels, delimiter=";", decimal=",",
                              full_timestamp=True, encoding="latin-1")  # fmt: skip
    source = open_source(path)
    assert source.time_unit(None) == "FILETIME"
    read = read_channels(path)
    np.testing.assert_allclose(read["fx"][0][:2], [-0.003, 0.002], atol=1e-12)
    np.testing.assert_allclose(read["iq_cmd"][0][:3], [0.0, 2e-4, 4e-4], atol=1e-12)
    assert "test_special([{äöü!?ß$²}])" in read


SCOPE_MAPPING = SignalMapping(
    current=ColumnMap(column="Strom-Sollwert"),  # by description (SymbolComment)
    motor_angle=ColumnMap(column="MAIN.fbX.nMotorEnc", scale=2 * math.pi / 2**17),  # symbol
    table_position=ColumnMap(column="scale_pos", scale=1e-9),
    force=ColumnMap(column="fx"),
)


def test_scope_channels_of_different_rates_refused_then_resampled(tmp_path: Path) -> None:
    channels = scope_channels(600)
    path = write_scope_export(tmp_path / "multi.csv", channels, delimiter=";", decimal=",")
    with pytest.raises(
        TimeBaseError,
        match=r"multi\.csv: the mapped channels are sampled at different rates \(current "
        r"'iq_cmd' every 200 µs, motor_angle 'motor_enc' every 1 ms, table_position "
        r"'scale_pos' every 1 ms, force_measured 'fx' every 5 ms\): read them with "
        r"resample='hold' or 'linear' \(onto 200 µs\)$",
    ):
        read_file(path, SCOPE_MAPPING)
    motor = np.array(channels[1].values, dtype=float) * (2 * math.pi / 2**17)
    fx = np.array(channels[-1].values, dtype=float)
    t_motor = np.arange(600) * 1e-3
    t_fx = -3e-3 + np.arange(len(fx)) * 5e-3
    for method in ("hold", "linear"):
        result = read_file(path, SCOPE_MAPPING, resample=method)
        trace = result.trace
        # The span all cover: from the 1 ms channels' start to the 5 ms channel's end.
        assert trace.time[0] == 0.0
        assert trace.time[-1] == pytest.approx(min(t_fx[-1], t_motor[-1]))
        np.testing.assert_allclose(trace.time, np.arange(len(trace)) * 2e-4, atol=1e-12)
        np.testing.assert_array_equal(
            trace.current, np.array(channels[0].values[: len(trace)], dtype=float)
        )
        if method == "hold":  # the sample at or before each instant, by hand
            k = np.floor(trace.time / 1e-3 + 1e-6).astype(int)
            np.testing.assert_array_equal(trace.motor_angle, motor[k])
            j = np.floor((trace.time + 3e-3) / 5e-3 + 1e-6).astype(int)
            np.testing.assert_array_equal(trace.force_measured, fx[j])
        else:
            np.testing.assert_allclose(trace.motor_angle, np.interp(trace.time, t_motor, motor),
                                       rtol=0, atol=1e-12)  # fmt: skip
            np.testing.assert_allclose(trace.force_measured, np.interp(trace.time, t_fx, fx),
                                       rtol=0, atol=1e-9)  # fmt: skip
        provenance = result.provenance["resample"]
        assert provenance["method"] == method
        assert provenance["sample_period"] == pytest.approx(2e-4)
        assert provenance["reference"] == "current"
        assert trace.meta.extra["resample"] == provenance
        assert result.channels["current"].description == "Strom-Sollwert"
        assert result.units["table_position"] == "nm"


def test_scope_alias_naming_several_channels_is_refused(tmp_path: Path) -> None:
    path = write_scope_export(tmp_path / "alias.csv", scope_channels(50))
    mapping = SCOPE_MAPPING.model_copy(update={"current": ColumnMap(column="MAIN.var_REAL")})
    with pytest.raises(MissingColumnError, match=r"'MAIN\.var_REAL' names 3 channels"):
        read_file(path, mapping, resample="hold")


@pytest.mark.parametrize("method", [None, "hold", "linear"])
def test_scope_chunked_read_equals_batch(tmp_path: Path, method: str | None) -> None:
    channels = scope_channels(6000)
    if method is None:  # one rate: drop the 0.2 ms and 5 ms channels
        channels = [c for c in channels if c.sample_time_ms == 1.0]
    mapping = SCOPE_MAPPING.model_copy(update={
        "current": ColumnMap(column="test space", scale=1e-3), "force": None,
    }) if method is None else SCOPE_MAPPING  # fmt: skip
    path = write_scope_export(tmp_path / "long.csv", channels, delimiter="\t")
    batch = read_file(path, mapping, resample=method).trace
    for chunk_size in (1000, 4097, 5000):
        chunks = list(open_trace(path, mapping, resample=method, chunk_size=chunk_size))
        assert len(chunks) > 1
        for name, values in batch.channels().items():
            joined = np.concatenate([getattr(c, name) for c in chunks])
            assert joined.tobytes() == values.tobytes(), (chunk_size, name)
        assert all(c.meta == batch.meta for c in chunks)


# --------------------------------------------------------------------------------------------
# SINUMERIK Solution Line trace XML: sparse, sample and hold, several intervals


def test_sinumerik_sparse_records_by_hand(tmp_path: Path) -> None:
    path = tmp_path / "hand.xml"
    path.write_text(
        '<?xml version="1.0" encoding="UTF-8"?>\n'
        "<!--XML file generated by SINUMERIK Solution Line Trace-->\n"
        "<traceSession><traceData><dataFrame>\n"
        '<dataSignal id="f1" interval="0.002000" datapointCount="6" name="fast"'
        ' description="Current setpoint"/>\n'
        '<dataSignal id="f2" interval="0.004000" datapointCount="3" name="slow"'
        ' description="Position actual value"/>\n'
        '<rec time="0.000000" f1="1" f2="10"/>\n'
        '<rec time="0.002000" f1="2"/>\n'  # 4 ms: nothing changed, no record
        '<rec time="0.006000" f1="3" f2="20"/>\n'  # f2 changes between its samples
        '<rec time="0.008000" f1="4"/>\n'  # 10 ms: f1 unchanged, no record
        "</dataFrame></traceData></traceSession>\n",
        encoding="utf-8",
    )
    read = read_channels(path, chunk_size=1)
    np.testing.assert_allclose(read["fast"][0], [0, 0.002, 0.004, 0.006, 0.008, 0.010])
    np.testing.assert_array_equal(read["fast"][1], [1, 2, 2, 3, 4, 4])
    np.testing.assert_allclose(read["slow"][0], [0, 0.004, 0.008])
    np.testing.assert_array_equal(read["slow"][1], [10, 10, 20])
    source = open_source(path)
    assert source.find("Current setpoint") == "fast"
    assert source.find("f2") == "slow"
    assert source.channels["slow"].stated_samples == 3


def servo_signals(n: int = 3000) -> list[TraceSignal]:
    t = np.arange(n) * 0.002
    current = np.round(2.0 * np.sin(2 * np.pi * 3 * t), 1)  # plateaus: sparse records
    enc1 = np.round(np.cumsum(np.where(np.arange(n) % 3 == 0, 0.004, 0.0)), 3)
    enc2 = np.round(enc1[::2] * 0.5 + 1.0, 3)
    return [
        TraceSignal("f4", "/Nck/!SD/nckServoDataActPos2ndEnc64 [u1, 1]",
                    "Position actual value measuring system 2 (64 bit)", 0.004, enc2, "length"),
        TraceSignal("f7", "/Nck/!SD/nckServoDataActCurr32 [u1, 1]",
                    "Torque-prod. Current act. Val. i(q) (32 bit)", 0.002, current, "current"),
        TraceSignal("f9", "/Nck/!SD/nckServoDataActPos1stEnc64 [u1, 1]",
                    "Position actual value measuring system 1 (64 bit)", 0.002, enc1, "length"),
    ]  # fmt: skip


SINUMERIK_MAPPING = SignalMapping(
    current=ColumnMap(column="Torque-prod. Current act. Val. i(q)"),  # by description
    motor_angle=ColumnMap(column="/Nck/!SD/nckServoDataActPos1stEnc64 [u1, 1]",
                          scale=2 * math.pi / 10.0),  # mm -> rad for a 10 mm lead
    table_position=ColumnMap(column="f4", scale=1e-3),  # by id; mm -> m
)  # fmt: skip


def test_sinumerik_multirate_trace_round_trip(tmp_path: Path) -> None:
    signals = servo_signals()
    path = write_sinumerik_trace(tmp_path / "servo.xml", signals)
    records = path.read_text(encoding="utf-8").count("<rec ")
    assert records < 3000  # sparse: fewer records than servo cycles
    assert detect_format(path) == "sinumerik-xml"
    read = read_channels(path, chunk_size=97)
    for signal in signals:
        time, values = read[signal.name]
        np.testing.assert_array_equal(values, signal.values)
        np.testing.assert_allclose(time, np.arange(len(values)) * signal.interval, atol=1e-12)
    with pytest.raises(TimeBaseError, match=r"table_position 'f4'|every 4 ms"):
        read_file(path, SINUMERIK_MAPPING)
    result = read_file(path, SINUMERIK_MAPPING, resample="hold")
    trace = result.trace
    assert result.time_base.sample_period == pytest.approx(0.002)
    k = np.floor(trace.time / 0.004 + 1e-6).astype(int)
    np.testing.assert_array_equal(trace.table_position, signals[0].values[k] * 1e-3)
    np.testing.assert_array_equal(trace.current, signals[1].values[: len(trace)])
    assert result.channels["current"].vendor["unitsType"] == "current"
    assert result.columns["table_position"] == "/Nck/!SD/nckServoDataActPos2ndEnc64 [u1, 1]"


@pytest.mark.parametrize("chunk_size", [1, 7, 50, 1000])
def test_sinumerik_chunked_read_equals_batch(tmp_path: Path, chunk_size: int) -> None:
    path = write_sinumerik_trace(tmp_path / "servo.xml", servo_signals(9000))
    batch = read_file(path, SINUMERIK_MAPPING, resample="linear").trace
    chunks = list(open_trace(path, SINUMERIK_MAPPING, resample="linear", chunk_size=chunk_size))
    assert len(chunks) > 1
    for name, values in batch.channels().items():
        assert np.concatenate([getattr(c, name) for c in chunks]).tobytes() == values.tobytes()


def test_sinumerik_no_value_marker_and_damaged_traces(tmp_path: Path) -> None:
    head = (
        '<?xml version="1.0"?><traceSession><traceData><dataFrame>\n'
        '<dataSignal id="f1" interval="0.002" datapointCount="4" name="a"/>\n'
    )
    path = tmp_path / "marker.xml"
    path.write_text(head + '<rec time="0" f1="9218868437227405312"/>\n<rec time="0.002" f1="5"/>\n'
                    '<rec time="0.004" f1="6"/>\n</dataFrame></traceData></traceSession>\n',
                    encoding="utf-8")  # fmt: skip
    time, values = read_channels(path)["a"]
    np.testing.assert_allclose(time, [0.002, 0.004, 0.006])
    np.testing.assert_array_equal(values, [5, 6, 6])
    back = tmp_path / "back.xml"
    back.write_text(head + '<rec time="0.004" f1="1"/>\n<rec time="0.002" f1="2"/>\n'
                    "</dataFrame></traceData></traceSession>\n", encoding="utf-8")  # fmt: skip
    with pytest.raises(TraceFormatError, match=r"back\.xml: the record at line 4 goes back"):
        read_channels(back)
    cut = tmp_path / "cut.xml"
    cut.write_text(head + '<rec time="0" f1="1"/>\n<rec time="0.0', encoding="utf-8")
    with pytest.raises(TraceFormatError, match=r"cut\.xml: invalid XML at line 4"):
        read_channels(cut)
    late = tmp_path / "late.xml"
    late.write_text(head + '<rec time="0" f1="1"/>\n<rec time="0.01" f1="2"/>\n'
                    "</dataFrame></traceData></traceSession>\n", encoding="utf-8")  # fmt: skip
    with pytest.raises(TraceFormatError, match=r"late\.xml: line 4: a value of 'f1' at 0\.01 s"):
        read_channels(late)
