"""Describing any file without a machine file: channels, clocks, bandwidth, command/actual."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from exports import ScopeChannel, write_scope_export, write_sinumerik_trace
from test_exports import SINUMERIK_MAPPING, servo_signals

from cutforce.io.describe import (
    describe_file,
    force_bandwidth,
    required_sample_period,
    signal_kind,
    tooth_pass_frequency,
)
from cutforce.io.formats import ChannelInfo


def test_bandwidth_rule() -> None:
    band = force_bandwidth(2e-3)
    assert (band.nyquist, band.usable) == (250.0, 50.0)
    tooth_pass = tooth_pass_frequency(10_000, 2)
    assert tooth_pass == pytest.approx(333.333, rel=1e-5)
    assert tooth_pass > band.nyquist  # a 2 ms servo trace cannot see a 333 Hz tooth pass
    assert required_sample_period(tooth_pass) == pytest.approx(0.3e-3)
    # The rule's reason: the backward second difference at f = 1 / (10 T) has the gain
    # sinc^2(pi f T) of the true second derivative, 3 % low.
    T, f = 50e-6, force_bandwidth(50e-6).usable
    w = 2 * math.pi * f
    gain = abs(2 - 2 * math.cos(w * T)) / (w * T) ** 2
    assert gain == pytest.approx(np.sinc(f * T) ** 2, rel=1e-12)
    assert gain == pytest.approx(0.968, abs=5e-4)
    with pytest.raises(ValueError, match="positive"):
        force_bandwidth(0.0)


@pytest.mark.parametrize(
    ("name", "description", "kind"),
    [
        ("/Nck/!SD/nckServoDataActCurr32 [u1, 7]", "Torque-prod. Current act. Val. i(q) (32 bit)",
         "actual"),
        ("/Nck/!SD/nckServoDataCmdTorque64 [u1, 1]", "Momenten-/Kraft-Sollwert (begrenzt)",
         "command"),
        ("nckServoDataActCurr64", "Momentenbildender Stromistwert", "actual"),
        ("iq_cmd_mA", "", "command"),
        ("Current setpoint X1", "", "command"),
        ("motor_enc_cnt", "", None),
        ("fIqCmd", "actual current", None),  # both: the export does not tell
    ],
)
def test_signal_kind(name: str, description: str, kind: str | None) -> None:
    found, evidence = signal_kind(ChannelInfo(name, description=description))
    assert found == kind
    assert bool(evidence) == (kind is not None or "both" in evidence)


def test_describe_sinumerik_trace_with_and_without_mapping(tmp_path: Path) -> None:
    path = write_sinumerik_trace(tmp_path / "servo.xml", servo_signals(2000))
    described = describe_file(path, chunk_size=100)
    assert described.format == "sinumerik-xml"
    assert described.time == "each channel's own time axis"
    by_name = {c.name: c for c in described.channels}
    current = by_name["/Nck/!SD/nckServoDataActCurr32 [u1, 1]"]
    assert (current.samples, current.sample_period) == (2000, 0.002)
    assert (current.kind, current.quantity) == ("actual", "current")
    assert current.bandwidth is not None
    assert current.bandwidth.usable == pytest.approx(50.0)
    assert current.minimum == pytest.approx(-2.0)
    assert current.maximum == pytest.approx(2.0)
    position = by_name["/Nck/!SD/nckServoDataActPos2ndEnc64 [u1, 1]"]
    assert (position.samples, position.sample_period, position.quantity) == (1000, 0.004,
                                                                             "position")
    assert described.read is None
    mapped = describe_file(path, SINUMERIK_MAPPING, resample="hold")
    assert mapped.read is not None
    assert len(mapped.read.trace) == 1999
    assert any("an actual value ('act' in its name)" in note for note in mapped.notes)
    assert any("usable to 50 Hz (Nyquist 250 Hz)" in note for note in mapped.notes)
    assert any("resampled (hold) onto 2 ms" in note for note in mapped.notes)


def test_describe_generic_csv_time_column_gaps_and_text(tmp_path: Path) -> None:
    path = tmp_path / "export.csv"
    keep = [k for k in range(300) if k not in (100, 101)]
    rows = [f"{50 * k},{k % 7}.5,{1000 + k},ok" for k in keep]
    path.write_text("t_us,iq_cmd_mA,motor_enc_cnt,status\n" + "\n".join(rows) + "\n",
                    encoding="utf-8")  # fmt: skip
    described = describe_file(path)
    assert described.time == "column 't_us', taken as time in µs from its name"
    by_name = {c.name: c for c in described.channels}
    current = by_name["iq_cmd_mA"]
    assert current.samples == 298
    assert current.sample_period == pytest.approx(50e-6)
    assert (current.gaps, current.missing) == (1, 2)
    assert (current.minimum, current.maximum) == (0.5, 6.5)
    assert current.kind == "command"
    assert by_name["status"].error == "text, not numbers"


def test_describe_scope_export_reads_symbol_comments(tmp_path: Path) -> None:
    channels = [
        ScopeChannel("iq", 0.05, [str(v) for v in range(100)], comment="Strom-Sollwert"),
        ScopeChannel("ist", 1.0, [str(v) for v in range(5)], comment="Lageistwert Motor"),
    ]
    path = write_scope_export(tmp_path / "scope.csv", channels, delimiter=";", decimal=",")
    by_name = {c.name: c for c in describe_file(path).channels}
    assert (by_name["iq"].kind, by_name["iq"].sample_period) == ("command", 5e-5)
    assert by_name["iq"].bandwidth is not None
    assert by_name["iq"].bandwidth.usable == 2000.0
    assert by_name["ist"].kind == "actual"
    assert by_name["ist"].info.vendor["SymbolComment"] == "Lageistwert Motor"
