"""The commands on streams: ``estimate`` writes what the batch chain writes, a failure mid-file
leaves nothing, ``inspect`` describes any file, ``--resample`` reaches the readers and the
outputs' provenance."""

from __future__ import annotations

import os
import re
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import test_commands
from exports import ScopeChannel, write_scope_export
from test_commands import (
    COUNT,
    MACHINE,
    assert_one_error,
    estimate_args,
    export_columns,
    invoke,
    write_export,
)

from cutforce import estimation
from cutforce.evaluation import score
from cutforce.friction import load_friction
from cutforce.identification.stage_file import load_stage
from cutforce.machine import load_machine
from cutforce.trace import Trace

chain = test_commands.chain  # the module-scoped fixture: machine files, stage, friction map

# -- estimate: streamed = batch -----------------------------------------------------------------


def batch_estimate(chain: SimpleNamespace, path: Path) -> object:
    machine = load_machine(chain.machine)
    stage = load_stage(chain.stage, machine)
    settings = estimation.EstimatorSettings.for_machine(machine, "medob")
    trace = estimation.read_trace(path, machine)
    return estimation.estimate_force(trace, stage, load_friction(chain.friction), settings)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_estimate_writes_what_estimate_force_and_write_estimate_give(chain, tmp_path, suffix):
    streamed = tmp_path / f"streamed{suffix}"
    result = invoke(*estimate_args(chain, chain.cut_files[0]), "-o", streamed)
    assert result.exit_code == 0, result.output + result.stderr
    estimate = batch_estimate(chain, chain.cut_files[0])
    batch = estimation.write_estimate(estimate, tmp_path / f"batch{suffix}")
    a, b = estimation.load_estimate(batch).columns, estimation.load_estimate(streamed).columns
    assert list(a) == list(b)
    for name in a:
        np.testing.assert_array_equal(b[name], a[name], err_msg=name)
    np.testing.assert_array_equal(b["force"], estimate.force)
    _, peak, error = score(estimate)
    assert f"{peak:.4g}" in result.output
    assert f"{error:.3g}" in result.output


def test_run_estimate_in_small_chunks_summarises_as_score(chain, tmp_path):
    machine = load_machine(chain.machine)
    stage = load_stage(chain.stage, machine)
    job = estimation.EstimateJob(
        chain.cut_files[0], tmp_path / "f.parquet", machine, stage,
        estimation.EstimatorSettings.for_machine(machine, "medob"),
        load_friction(chain.friction), chunk_size=997,
    )  # fmt: skip
    summary = estimation.run_estimate(job)
    estimate = batch_estimate(chain, chain.cut_files[0])
    want = score(estimate)
    assert summary.samples == len(estimate)
    assert summary.valid == int(estimate.valid.sum())
    assert summary.force_peak == want.force_peak
    assert summary.force_mean == pytest.approx(want.force_mean, rel=1e-12)
    assert summary.error_std == pytest.approx(want.error_std, rel=1e-12)
    back = estimation.load_estimate(job.output)
    np.testing.assert_array_equal(back.columns["force"], estimate.force)
    assert back.meta["source"] == str(chain.cut_files[0])


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_bad_row_after_many_chunks_leaves_no_output(chain, tmp_path, suffix):
    cut = chain.cuts[0]
    bad_row = len(cut) - 100
    path = write_export(tmp_path / "late.csv", export_columns(cut), {("lin_nm", bad_row): "x"})
    machine = load_machine(chain.machine)
    job = estimation.EstimateJob(
        path, tmp_path / f"late.force{suffix}", machine, load_stage(chain.stage, machine),
        estimation.EstimatorSettings.for_machine(machine, "medob"),
        load_friction(chain.friction), chunk_size=500,
    )  # fmt: skip
    with pytest.raises(ValueError, match=rf"late\.csv: .*'lin_nm'.* row {bad_row + 2}"):
        estimation.run_estimate(job)
    assert sorted(os.listdir(tmp_path)) == ["late.csv"]  # no output, no temporary file
    result = invoke(*estimate_args(chain, path), "-o", tmp_path / f"out{suffix}")
    assert_one_error(result, "late.csv", f"row {bad_row + 2}")
    assert result.stdout == ""
    assert sorted(os.listdir(tmp_path)) == ["late.csv"]


# -- a Scope export with the force at a slower rate ------------------------------------------


SCOPE_SIGNALS = f"""[signals]
current = {{ column = "iq_cmd", scale = 1e-3 }}
motor_angle = {{ column = "enc", scale = {COUNT!r} }}
table_position = {{ column = "lin", scale = 1e-9 }}
"""


def scope_export(path: Path, trace: Trace, *, slow: str, every: int) -> Path:
    """The trace as a Scope export, channel ``slow`` logged every ``every`` samples."""
    columns = export_columns(trace)
    names = {"iq_mA": "iq_cmd", "enc_cnt": "enc", "lin_nm": "lin", "fx_N": "fx"}
    comments = {"iq_cmd": "Strom-Sollwert"}
    channels = []
    for column, values in columns.items():
        if column not in names:  # the time: each Scope group has its own
            continue
        name = names[column]
        step = every if name == slow else 1
        channels.append(ScopeChannel(
            name, 0.05 * step, [repr(v) for v in values[::step].tolist()],
            data_type="INT64" if values.dtype.kind == "i" else "REAL64",
            comment=comments.get(name, ""),
        ))  # fmt: skip
    return write_scope_export(path, channels, delimiter=";")


def machine_file(chain: SimpleNamespace, path: Path, force: bool) -> Path:
    catalog = MACHINE.split("[signals]")[0]
    path.write_text(catalog + SCOPE_SIGNALS + ('force = { column = "fx" }\n' if force else ""))
    return path


def test_estimate_resamples_on_request_and_records_it(chain, tmp_path):
    export = scope_export(tmp_path / "scope_cut.csv", chain.cuts[0], slow="fx", every=4)
    machine = machine_file(chain, tmp_path / "scope.toml", force=True)
    args = ["estimate", export, "--machine", machine, "--stage", chain.stage,
            "--friction", chain.friction]
    refused = invoke(*args, "-o", tmp_path / "f.parquet")
    assert_one_error(refused, "scope_cut.csv", "sampled at different rates",
                     "force_measured 'fx' every 200 µs", "resample=")
    assert not (tmp_path / "f.parquet").exists()
    result = invoke(*args, "--resample", "hold", "-o", tmp_path / "f.parquet")
    assert result.exit_code == 0, result.output + result.stderr
    written = estimation.load_estimate(tmp_path / "f.parquet")
    assert written.meta["resample"]["method"] == "hold"
    assert written.meta["resample"]["sample_period"] == pytest.approx(50e-6)
    # the mapped signals are the CSV export's: the same force
    direct = batch_estimate(chain, chain.cut_files[0])
    n = len(written.columns["force"])
    np.testing.assert_allclose(written.columns["force"], direct.force[:n], rtol=0, atol=1e-6)


def test_friction_resamples_each_run_and_records_it(chain, tmp_path):
    runs = [scope_export(tmp_path / f"idle{k}.csv", chain.idle_traces[k], slow="lin", every=2)
            for k in range(5)]
    machine = machine_file(chain, tmp_path / "scope.toml", force=False)
    args = ["friction", *runs, "--machine", machine, "--stage", chain.stage]
    refused = invoke(*args, "-o", tmp_path / "map.parquet")
    assert_one_error(refused, "idle0.csv", "sampled at different rates")
    result = invoke(*args, "--resample", "linear", "-o", tmp_path / "map.parquet")
    assert result.exit_code == 0, result.output + result.stderr
    fmap = load_friction(tmp_path / "map.parquet")
    assert fmap.provenance.resample == ("linear",) * 5
    assert load_friction(chain.friction).provenance.resample == ("",) * 5


# -- inspect --------------------------------------------------------------------------------------


def test_inspect_without_machine_lists_every_channel_with_its_bandwidth(chain, tmp_path):
    export = scope_export(tmp_path / "scope_cut.csv", chain.cuts[0], slow="fx", every=40)
    result = invoke("inspect", export)
    assert result.exit_code == 0, result.output + result.stderr
    out = result.stdout
    assert re.search(r"format\s+│\s+twincat-scope-csv", out)
    assert re.search(r"time\s+│\s+each channel's own time axis", out)
    n = len(chain.cuts[0])
    assert re.search(rf"iq_cmd\s+│\s+Strom-Sollwert\s+│.*│\s+50 µs\s+│\s+{n}\s+│", out)
    assert re.search(r"iq_cmd.*│\s+2000 / 10000\s+│\s+command \('cmd' in its name\)", out)
    assert re.search(r"fx\s+│.*│\s+2 ms\s+│\s+\d+\s+│.*│\s+0 \(0\)\s+│\s+50 / 250\s+│\s+unknown",
                     out)
    caption = " ".join(out.split())
    assert "usable to 1/(10 T)" in caption
    assert ("Sampled every 2 ms: cannot see a 333 Hz tooth pass; it follows the force to 50 Hz"
            " (Nyquist 250 Hz), a tooth pass up to 1500 min⁻¹ with 2 flutes.") in caption
    assert "Sampled every 50 µs" not in caption


def test_inspect_with_machine_shows_the_mapping_notes_and_resampling(chain, tmp_path):
    export = scope_export(tmp_path / "scope_cut.csv", chain.cuts[0], slow="fx", every=4)
    machine = machine_file(chain, tmp_path / "scope.toml", force=True)
    refused = invoke("inspect", export, "--machine", machine)
    assert_one_error(refused, "sampled at different rates")
    assert refused.stdout == ""
    result = invoke("inspect", export, "--machine", machine, "--resample", "linear")
    assert result.exit_code == 0, result.output + result.stderr
    out = result.stdout
    assert re.search(r"current\s+│\s+A\s+│\s+iq_cmd", out)
    assert re.search(r"notes\s+│\s+current 'iq_cmd' is a command \('cmd' in its name\)", out)
    assert "resampled (linear) onto 50 µs, the period of current" in out
    assert re.search(r"samples\s+│\s+\d+", out)
