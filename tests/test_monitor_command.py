"""``cutforce monitor`` end to end on small simulated files (written once per module).

The user's files as ``cutforce demo`` writes them (machine file, identified stage, a Kalman
friction map from idle runs), then process scenarios of the virtual stage logged without
their truth: the truth (when the flute broke) is read only to judge the command.
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from cutforce import cli, simulation
from cutforce.demo import identify_virtual_stage
from cutforce.estimation import (
    EstimatorSettings,
    build_friction_map,
    load_estimate,
    read_traces,
)
from cutforce.friction import save_friction
from cutforce.io import save_trace
from cutforce.monitoring import read_events

SPEED = 7000.0  # min^-1
FULL = 0.6  # s of full engagement: ~70 revolutions
REV = 60.0 / SPEED


def invoke(*args: object) -> object:
    return CliRunner(env={"COLUMNS": "300"}).invoke(cli.main, [str(a) for a in args])


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    root = tmp_path_factory.mktemp("monitor")
    cfg = simulation.load_preset("paper2016")
    ident = identify_virtual_stage(cfg, root, 1)
    idle = []
    for run in range(1, 4):
        trace = simulation.simulate(cfg, "idle", spindle_speed=SPEED, run=run, seed=10 + run,
                                    duration=FULL)
        idle.append(save_trace(trace.without_truth(), root / f"idle{run}.parquet"))
    settings = EstimatorSettings.for_machine(ident.machine, "kalman")
    fmap = build_friction_map(read_traces(idle, ident.machine), ident.stage, settings,
                              discard=1, stage_label="stage.toml")
    save_friction(fmap, root / "friction.parquet")
    truth = {}
    parts = {"good1": ("straight", {}, FULL), "good2": ("straight", {}, FULL),
             "good3": ("straight", {}, FULL), "broken": ("breakage", {}, FULL),
             "short": ("straight", {}, 0.45)}
    for k, (name, (scenario, params, duration)) in enumerate(parts.items()):
        trace = simulation.simulate(cfg, scenario, spindle_speed=SPEED, run=4, seed=40 + k,
                                    duration=duration, scenario_params=params)
        truth[name] = trace.meta.extra
        save_trace(trace.without_truth(), root / f"{name}.parquet")
    return SimpleNamespace(root=root, truth=truth, machine=root / "machine.toml",
                           stage=root / "stage.toml", friction=root / "friction.parquet")


def monitor(files: SimpleNamespace, *inputs: object, speed: float = SPEED,
            extra: tuple = ()) -> tuple[object, Path]:  # fmt: skip
    out = files.root / "events.jsonl"
    out.unlink(missing_ok=True)
    args = ["monitor", *inputs, "--machine", files.machine, "--stage", files.stage,
            "--friction", files.friction, "--spindle-speed", speed, "--flutes", 2,
            "-o", out, *extra]
    return invoke(*args), out


def test_breakage_is_reported_after_the_break_within_a_few_revolutions(files):
    result, out = monitor(files, files.root / "broken.parquet")
    assert result.exit_code == 0, result.output + result.stderr
    t_break = files.truth["broken"]["events"][0]["time"]
    breakage = [e for e in read_events(out) if e.kind == "breakage"]
    assert breakage, result.output
    first = breakage[0]
    assert first.severity == "alarm"
    assert t_break <= first.detected_at <= t_break + 3 * REV
    assert first.data["file"].endswith("broken.parquet")
    # every line has the documented fields
    record = json.loads(out.read_text().splitlines()[0])
    assert {"time", "kind", "severity", "value", "threshold", "detail"} <= set(record)
    assert "breakage" in result.stdout
    assert "ALARM" in result.stdout


def test_straight_cut_gives_no_alarm_and_report_is_self_contained(files):
    report = files.root / "report.html"
    result, out = monitor(files, files.root / "good1.parquet",
                          extra=("--report", report))  # fmt: skip
    assert result.exit_code == 0, result.output + result.stderr
    assert [e for e in read_events(out) if e.severity == "alarm"] == []
    html = report.read_text()
    assert "data:image/png;base64," in html
    assert "<script" not in html
    assert "good1.parquet" in html


def test_references_are_taught_and_the_parts_monitored_against_them(files):
    report = files.root / "report-ref.html"
    result, out = monitor(files, files.root / "good3.parquet", files.root / "broken.parquet",
                          extra=("--reference", files.root / "good1.parquet", "--reference",
                                 files.root / "good2.parquet", "--report", report))
    assert result.exit_code == 0, result.output + result.stderr
    events = read_events(out)
    good = [e for e in events if e.data["file"].endswith("good3.parquet")]
    assert [e for e in good if e.severity == "alarm"] == []
    assert any(e.kind == "breakage" for e in events if e.data["file"].endswith("broken.parquet"))
    assert "reference" in result.stdout
    assert report.read_text().count("data:image/png;base64,") == 6  # 4 forces, 2 envelopes


def test_a_reference_of_another_program_is_refused(files):
    result, out = monitor(files, files.root / "good1.parquet",
                          extra=("--reference", files.root / "short.parquet"))
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ")
    assert "good1.parquet" in lines[-1]
    assert "another program" in lines[-1]
    assert "short.parquet" in lines[-1]
    assert not out.exists()


def test_a_wrong_spindle_speed_warns_naming_both(files):
    result, _ = monitor(files, files.root / "good1.parquet", speed=7500)
    assert result.exit_code == 0, result.output + result.stderr
    warning = " ".join(result.stderr.split())
    assert "spindle speed 7500 min^-1" in warning
    assert "7003 min^-1" in warning
    # a reference cut into tooth windows of the wrong speed teaches nothing: refused
    refused, out = monitor(files, files.root / "good1.parquet", speed=7500,
                           extra=("--reference", files.root / "good2.parquet"))
    assert refused.exit_code == 1
    assert "good2.parquet: not a good part to teach at this speed: spindle speed 7500" in (
        " ".join(refused.stderr.split()))
    assert "check --spindle-speed" in refused.stderr
    assert not out.exists()


def test_an_estimate_file_is_monitored_like_its_trace(files):
    est = files.root / "broken.force.parquet"
    done = invoke("estimate", files.root / "broken.parquet", "--machine", files.machine,
                  "--stage", files.stage, "--friction", files.friction, "--method", "kalman",
                  "-o", est)
    assert done.exit_code == 0, done.output + done.stderr
    _from_trace, out = monitor(files, files.root / "broken.parquet")
    expected = read_events(out)
    result, out = monitor(files, est)
    assert result.exit_code == 0, result.output + result.stderr
    assert read_events(out) == [
        type(e)(**{**e.__dict__, "data": {**e.data, "file": str(est)}}) for e in expected]
    # nothing is estimated here: no friction map is asked for (or checked against --method)
    bare = invoke("monitor", est, "--machine", files.machine, "--stage", files.stage,
                  "--method", "medob", "--spindle-speed", SPEED, "--flutes", 2, "-o", out)
    assert bare.exit_code == 0, bare.output + bare.stderr
    assert "friction" not in bare.stderr
    assert read_events(out) == [
        type(e)(**{**e.__dict__, "data": {**e.data, "file": str(est)}}) for e in expected]
    # the friction margin goes along: in doubt only into the stop at the end of the move
    margin = load_estimate(est).columns["friction_margin"]
    doubt = np.flatnonzero(margin > 0.0)
    assert doubt.size > 0
    assert doubt[0] > 0.9 * margin.size


def test_an_estimate_made_with_a_relative_path_finds_its_trace_from_elsewhere(
    files, monkeypatch, tmp_path
):
    monkeypatch.chdir(files.root)  # the estimate records the source as given: relative
    done = invoke("estimate", "broken.parquet", "--machine", files.machine, "--stage",
                  files.stage, "--friction", files.friction, "--method", "kalman",
                  "-o", "broken.rel.force.parquet")  # fmt: skip
    assert done.exit_code == 0, done.output + done.stderr
    assert load_estimate(files.root / "broken.rel.force.parquet").meta["source"] == (
        "broken.parquet")
    monkeypatch.chdir(tmp_path)
    result, out = monitor(files, files.root / "broken.rel.force.parquet")
    assert result.exit_code == 0, result.output + result.stderr
    assert "without table position" not in " ".join(result.stderr.split())
    assert any(e.kind == "breakage" for e in read_events(out))


def test_an_estimate_csv_without_position_warns_and_still_finds_the_breakage(files):
    csv = files.root / "broken.force.csv"
    done = invoke("estimate", files.root / "broken.parquet", "--machine", files.machine,
                  "--stage", files.stage, "--friction", files.friction, "--method", "kalman",
                  "-o", csv)
    assert done.exit_code == 0, done.output + done.stderr
    result, out = monitor(files, csv)
    assert result.exit_code == 0, result.output + result.stderr
    assert "without table position" in " ".join(result.stderr.split())
    assert any(e.kind == "breakage" for e in read_events(out))
    refused, _ = monitor(files, files.root / "good1.parquet", extra=("--reference", csv))
    assert refused.exit_code == 1
    assert "a reference needs the table position" in refused.stderr


def test_a_bad_column_exits_1_with_one_line_and_writes_nothing(files):
    bad = files.root / "bad.csv"
    bad.write_text("time,force,valid\n0.0,1.0,true\n0.00005,abc,true\n0.0001,1.0,true\n")
    report = files.root / "bad.html"
    result, out = monitor(files, bad, extra=("--report", report))
    assert result.exit_code == 1
    lines = result.stderr.strip().splitlines()
    assert lines[-1].startswith("error: ")
    assert "bad.csv" in lines[-1]
    assert "column 'force', row 3" in lines[-1]
    assert not out.exists()
    assert not report.exists()


def test_a_negative_friction_margin_exits_1_naming_the_row(files):
    bad = files.root / "bad-margin.csv"
    bad.write_text("time,force,valid,friction_margin\n0.0,1.0,true,0.0\n0.00005,1.0,true,0.0\n"
                   "0.0001,1.0,true,-3.0\n")  # fmt: skip
    result, out = monitor(files, bad)
    assert result.exit_code == 1
    assert "bad-margin.csv: column 'friction_margin', row 4" in result.stderr
    assert not out.exists()


@pytest.fixture(scope="module")
def taught(files: SimpleNamespace) -> SimpleNamespace:
    """good1 and good2 taught and monitored once, the reference saved (--save-reference)."""
    ref = files.root / "reference.json"
    result, out = monitor(files, files.root / "good3.parquet", files.root / "broken.parquet",
                          extra=("--reference", files.root / "good1.parquet", "--reference",
                                 files.root / "good2.parquet", "--save-reference", ref))
    assert result.exit_code == 0, result.output + result.stderr
    kept = files.root / "events-taught.jsonl"
    out.replace(kept)
    return SimpleNamespace(reference=ref, events=kept, output=result.output)


def test_a_saved_reference_gives_the_events_of_its_traces(files, taught):
    assert "reference (2 good parts) saved to" in taught.output
    result, out = monitor(files, files.root / "good3.parquet", files.root / "broken.parquet",
                          extra=("--reference-file", taught.reference))
    assert result.exit_code == 0, result.output + result.stderr
    parts = [line for line in taught.events.read_text().splitlines()
             if json.loads(line)["data"]["role"] == "part"]  # fmt: skip
    assert any(json.loads(line)["kind"] == "breakage" for line in parts)
    assert out.read_text().splitlines() == parts
    # teach only (no TRACE, no -o): the same reference
    again = files.root / "reference-again.json"
    result = invoke("monitor", "--reference", files.root / "good1.parquet", "--reference",
                    files.root / "good2.parquet", "--save-reference", again, "--machine",
                    files.machine, "--stage", files.stage, "--friction", files.friction,
                    "--spindle-speed", SPEED, "--flutes", 2)
    assert result.exit_code == 0, result.output + result.stderr
    assert again.read_text() == taught.reference.read_text()


@pytest.mark.parametrize(("part", "speed", "reason"), [
    ("good3", 7300.0, "spindle speed 7300 min^-1, the reference's 7000 min^-1"),
    ("short", SPEED, "its path is"),
])  # fmt: skip
def test_a_reference_file_of_another_program_is_refused(files, taught, part, speed, reason):
    result, out = monitor(files, files.root / f"{part}.parquet", speed=speed,
                          extra=("--reference-file", taught.reference))
    assert result.exit_code == 1, result.output
    line = result.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    assert "reference.json" in line
    assert "another program" in line
    assert reason in line
    assert not out.exists()


@pytest.mark.parametrize(("text", "reason"), [
    (None, "not JSON"),  # truncated
    ('{"format": "something/else"}', "not a cutforce teach-in reference"),
    ('{"format": "cutforce.teach-in/1", "parts": 2}', "damaged teach-in reference"),
])  # fmt: skip
def test_a_damaged_or_foreign_reference_file_is_refused(files, taught, text, reason):
    bad = files.root / "bad-reference.json"
    bad.write_text(taught.reference.read_text()[:200] if text is None else text)
    result, out = monitor(files, files.root / "good3.parquet",
                          extra=("--reference-file", bad))
    assert result.exit_code == 1, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: ")
    assert "bad-reference.json" in lines[0]
    assert reason in lines[0]
    assert not out.exists()
