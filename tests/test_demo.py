"""``cutforce demo``: a new user's first contact, end to end (the ``--quick`` variant).

The README's first command is ``pip install . && cutforce demo``; the demo runs here
in-process through click's CliRunner as ``cutforce demo --quick`` (two speeds, short cuts),
which takes every step the full demo takes.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import pytest
from click.testing import CliRunner
from test_reporting import SECTIONS, check_page, sections

from cutforce import cli, demo
from cutforce.identification.stage_file import load_stage
from cutforce.io import load_trace
from cutforce.methods import METHODS
from cutforce.simulation import load_preset
from cutforce.studies import spindle_sweep_study

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo") / "cutforce-demo"
    result = CliRunner().invoke(cli.main, ["demo", "--quick", "--out", str(out)])
    return out, result


def test_readme_python_example_runs_on_the_demo_files(run, monkeypatch, capsys):
    out, result = run
    assert result.exit_code == 0, result.output
    blocks = re.findall(r"```python\n(.*?)\n```", README.read_text(encoding="utf-8"), re.S)
    assert len(blocks) == 1
    code = blocks[0]
    assert len([line for line in code.splitlines() if line.strip()]) <= 11
    monkeypatch.chdir(out.parent)  # the example reads cutforce-demo/...
    exec(compile(code, "README.md", "exec"), {})
    printed = capsys.readouterr().out
    found = re.search(r"Score\(force_mean=(\S+), force_peak=(\S+), error_std=(\S+)\)", printed)
    assert found is not None, printed
    _, peak, error = (float(v) for v in found.groups())
    assert 50.0 < peak < 400.0  # a 2-flute slot at 10 000 min^-1 peaks near 150 N
    assert 0.0 < error < 5.0  # the paper's target for MEDOB up to 10 000 min^-1


def test_readme_first_command_is_the_demo():
    first = re.search(r"```bash\n(.*?)\n```", README.read_text(encoding="utf-8"), re.S)
    assert first is not None
    assert first.group(1).strip() == "pip install . && cutforce demo"


def test_demo_quick_exits_0_and_prints_the_table_and_next_steps(run):
    out, result = run
    assert result.exit_code == 0, result.output
    text = result.stdout
    assert "estimation error std [N]" in text
    for method in tuple(METHODS):
        assert method in text
    for speed in demo.QUICK_SPEEDS:
        assert re.search(rf"^\s*{speed:g}\s", text, re.M), speed
    assert "raw → lag" in text
    assert "cutforce report --machine" in text  # what to run next, on these files
    assert "On your own machine" in text
    assert f"{out}/traces/cut-10000.parquet" in text


def test_demo_writes_the_files_a_user_can_rerun_commands_on(run):
    out, _ = run
    n_speeds, n_config = len(demo.QUICK_SPEEDS), 2 * len(tuple(METHODS))
    for name in ("machine.toml", "stage.toml", "sweep.parquet", "errors.json", "report.html"):
        assert (out / name).is_file(), name
    assert len(list((out / "traces").glob("idle-*-run*.parquet"))) == 5 * n_speeds
    assert len(list((out / "traces").glob("cut-*.parquet"))) == n_speeds
    assert len(list((out / "friction").glob("*.parquet"))) == n_speeds * n_config
    records = json.loads((out / "errors.json").read_text(encoding="utf-8"))
    assert len(records) == n_speeds * n_config
    assert not list(out.rglob("*.tmp"))


def test_demo_logs_hold_no_truth_and_the_stage_is_identified(run):
    out, _ = run
    for path in (out / "traces").glob("*.parquet"):
        trace = load_trace(path)
        assert trace.force_true is None, path
        assert (trace.force_measured is not None) or path.name.startswith("idle")
    stage = load_stage(out / "stage.toml")
    assert stage.source.startswith("identified from sweep.parquet")
    assert stage.chain is not None  # model="auto" found the higher modes


def test_demo_report_is_complete(run):
    out, _ = run
    text = (out / "report.html").read_text(encoding="utf-8")
    page = check_page(text)
    assert sections(page) == set(SECTIONS)
    assert page.tags["img"] >= 3 + 2 * len(demo.QUICK_SPEEDS) + 1
    command = re.search(r"<td>command</td><td>([^<]*)</td>", text)
    assert command is not None  # the command in the provenance
    assert command.group(1) == f"cutforce demo --out {out} --quick"


def test_demo_numbers_equal_the_spindle_sweep_study(run):
    """Files, stage file and maps on disk change nothing: the demo (traces, stage and maps read
    back from its folder) and the in-memory study give the same errors, bit for bit."""
    out, _ = run
    records = json.loads((out / "errors.json").read_text(encoding="utf-8"))
    study = spindle_sweep_study(
        load_preset("paper2016"), demo.QUICK_SPEEDS, stage=load_stage(out / "stage.toml"),
        methods=tuple(METHODS), cut_duration=demo.QUICK_DURATION, seed=demo.DEMO_SEED,
    )
    assert len(study.records) == len(records)
    for mine, theirs in zip(records, study.records, strict=True):
        assert (mine["spindle_speed"], mine["method"], mine["lag_compensation"]) == (
            theirs.spindle_speed, theirs.method, theirs.lag_compensation)
        assert mine["error_std"] == theirs.error_std
        assert mine["friction_deviation"] == list(theirs.friction_deviation)


def test_printed_report_command_reproduces_the_demo_errors(run, tmp_path):
    out, _ = run
    cut = out / "traces" / "cut-10000.parquet"
    result = CliRunner().invoke(cli.main, [
        "report", "--machine", str(out / "machine.toml"), "--stage", str(out / "stage.toml"),
        "--friction", str(out / "friction"), "--method", "medob", str(cut),
        "-o", str(tmp_path / "r.html"),
    ])
    assert result.exit_code == 0, result.output
    records = json.loads((out / "errors.json").read_text(encoding="utf-8"))
    for r in records:
        if r["spindle_speed"] == 10000.0 and r["method"] == "medob":
            assert f"{r['error_std']:.2f}" in result.stdout


def test_the_printed_monitor_command_runs_on_the_demo_files(run):
    """The demo's printed hint for the tool monitors works as printed (Kalman map, that speed)."""
    out, result = run
    (line,) = [x for x in result.output.splitlines() if x.strip().startswith("cutforce monitor")
               and str(out) in x]
    args = shlex.split(line.split("#")[0])[1:]
    invoked = CliRunner().invoke(cli.main, args)
    assert invoked.exit_code == 0, invoked.output
    speed = demo.QUICK_SPEEDS[-1]
    assert f"--spindle-speed {speed:g} --flutes {load_preset('paper2016').cutting.flutes}" in line
    events = out / f"events-{round(speed):05d}.jsonl"
    kinds = {json.loads(x)["kind"] for x in events.read_text().splitlines()}
    assert kinds <= {"breakage", "chipping", "chatter", "overload"}
