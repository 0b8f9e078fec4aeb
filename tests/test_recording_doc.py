"""docs/recording.md: its machine files read exports laid out as the controls write them,
with the channel names of genuine files; its sample-period table follows the stated rule."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from exports import ScopeChannel, TraceSignal, write_scope_export, write_sinumerik_trace
from test_exports import GENUINE

from cutforce.io import read_file
from cutforce.io.describe import required_sample_period, tooth_pass_frequency
from cutforce.machine import Machine, load_machine

DOC = Path(__file__).resolve().parent.parent / "docs" / "recording.md"


def machine_files(tmp_path: Path) -> dict[str, Machine]:
    blocks = re.findall(r"```toml\n(.*?)```", DOC.read_text(encoding="utf-8"), re.DOTALL)
    machines = {}
    for block in blocks:
        name = re.match(r"# machine file: (\S+)", block)
        assert name, block[:40]
        path = tmp_path / f"{name.group(1)}.toml"
        path.write_text(block, encoding="utf-8")
        machines[name.group(1)] = load_machine(path)
    return machines


def test_every_documented_machine_file_loads(tmp_path: Path) -> None:
    assert set(machine_files(tmp_path)) == {"sinumerik", "twincat", "pytcs-sample", "csv"}


def test_sinumerik_machine_file(tmp_path: Path) -> None:
    machine = machine_files(tmp_path)["sinumerik"]
    k = np.arange(2000)
    torque = np.round(0.8 * np.sin(2 * np.pi * k / 250), 3)  # N·m
    ms1 = np.round(10.0 + 0.002 * k, 4)  # mm
    ms2 = np.round(10.0 + 0.002 * k - 0.0005 * np.sin(k / 30), 4)
    path = write_sinumerik_trace(tmp_path / "servo.xml", [
        TraceSignal("f1", "/Nck/!SD/nckServoDataCmdTorque64 [u1, 1]",
                    "Momenten-/Kraft-Sollwert (begrenzt)", 0.002, torque, "torque"),
        TraceSignal("f2", "/Nck/!SD/nckServoDataActPos1stEnc64 [u1, 1]",
                    "Lageistwert Messsystem 1", 0.002, ms1, "length"),
        TraceSignal("f3", "/Nck/!SD/nckServoDataActPos2ndEnc64 [u1, 1]",
                    "Lageistwert Messsystem 2", 0.002, ms2, "length"),
    ])  # fmt: skip
    trace = read_file(path, machine.signals).trace
    np.testing.assert_allclose(trace.current, torque / 0.64, rtol=1e-15)
    np.testing.assert_allclose(trace.motor_angle, ms1 * 2 * math.pi / 5.0, rtol=1e-15)
    np.testing.assert_allclose(trace.table_position, ms2 * 1e-3, rtol=1e-15)
    assert trace.sample_period == 0.002


def test_twincat_machine_file(tmp_path: Path) -> None:
    machine = machine_files(tmp_path)["twincat"]
    n = 400
    torque = (300 * np.sin(np.arange(n) / 9)).round()
    path = write_scope_export(tmp_path / "scope.csv", [
        ScopeChannel("TorqueCommand", 0.25, [str(v) for v in torque]),
        ScopeChannel("MotorPosition", 0.25, [str(1000 + 40 * k) for k in range(n)], "INT64"),
        ScopeChannel("ScalePosition", 0.25, [str(200 * k) for k in range(n)], "INT64"),
        ScopeChannel("Fx", 0.25, [f"{v:.2f}" for v in np.linspace(0, 20, n)], unit="N (Force)"),
    ], delimiter=";", decimal=",", eof=True)  # fmt: skip
    result = read_file(path, machine.signals)
    assert result.time_base.sample_period == pytest.approx(0.25e-3)
    assert result.trace.table_position[-1] == pytest.approx(200 * (n - 1) * 1e-9)
    assert result.units["force_measured"] == "N"


def test_pytcs_sample_machine_file(tmp_path: Path) -> None:
    machine = machine_files(tmp_path)["pytcs-sample"]
    names = ["var_REAL64", "var_INT32", "var_INT16"]  # as in the genuine exports
    path = write_scope_export(tmp_path / "replica.csv", [
        ScopeChannel(name, 1.0, [str(v) for v in range(1000)]) for name in names
    ])  # fmt: skip
    assert len(read_file(path, machine.signals).trace) == 1000
    if GENUINE is not None:
        for setting in ("default", "Seperator_3", "ExcludeDoubleTimestamp_true-SortChannels_false"):
            genuine = GENUINE / f"tc3_scope_3_4_3145_3-{setting}.csv"
            trace = read_file(genuine, machine.signals).trace
            assert len(trace) == 1000
            np.testing.assert_array_equal(trace.current, np.arange(1000) * 1e-3)


def test_csv_machine_file(tmp_path: Path) -> None:
    machine = machine_files(tmp_path)["csv"]
    k = np.arange(3000)
    rows = [f"{50 * i},{1000 * math.sin(i / 40):.3f},{5 * i},{300 * i},{math.cos(i):.4f}"
            for i in k]  # fmt: skip
    path = tmp_path / "export.csv"
    path.write_text("t_us,iq_cmd_mA,motor_enc_cnt,scale_pos_nm,fx_dyn_N\n" + "\n".join(rows),
                    encoding="utf-8")  # fmt: skip
    trace = read_file(path, machine.signals).trace
    np.testing.assert_array_equal(trace.motor_angle, 5 * k * (2 * math.pi / 2**17))
    assert trace.sample_period == 50e-6


def test_sample_period_table_follows_the_rule() -> None:
    text = DOC.read_text(encoding="utf-8")
    rows = re.findall(r"^\| ([\d ]+) \| (\d+) \| ([\d.]+) ms \|", text, re.MULTILINE)
    assert len(rows) == 5
    for speed, tooth_pass, period in rows:
        f = tooth_pass_frequency(float(speed.replace(" ", "")), 2)
        assert round(f) == int(tooth_pass)
        assert float(period) == pytest.approx(required_sample_period(f) * 1e3, abs=0.006)
    assert re.search(r"\| the sweep to 1 000 Hz \| 1 000 \| 0\.10 ms \|", text)
    assert required_sample_period(1000.0) == pytest.approx(0.1e-3)
