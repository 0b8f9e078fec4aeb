"""The cutforce command line: help, simulate, demo, exit codes, progress reporting."""

from __future__ import annotations

import io
import math
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner
from rich.console import Console

import cutforce
from cutforce import Trace, TraceMeta, cli, demo
from cutforce.cli import simulate as cli_simulate
from cutforce.cli.common import TraceProgress
from cutforce.io import load_trace


def fake_trace(n: int, seed: int, scenario: str) -> Trace:
    rng = np.random.default_rng(seed)
    period = 1e-4
    return Trace(
        time=np.arange(n) * period,
        current=rng.normal(0.0, 2.0, n),
        motor_angle=np.linspace(0.0, 3.0, n),
        table_position=np.linspace(0.0, 1e-3, n),
        force_measured=rng.normal(40.0, 5.0, n),
        force_true=rng.normal(40.0, 5.0, n),
        meta=TraceMeta(
            sample_period=period, preset="fake", scenario=scenario, feed_rate=0.01, seed=seed
        ),
    )


class FakeSimulation:
    """Stands in for cutforce.simulation: records calls, reports progress, returns a trace."""

    def __init__(self, error: Exception | None = None) -> None:
        self.error = error
        self.presets: list[str] = []
        self.calls: list[tuple[Any, str, dict[str, Any]]] = []
        self.last_trace: Trace | None = None

    def load_preset(self, name: str) -> SimpleNamespace:
        self.presets.append(name)
        return SimpleNamespace(name=name)

    def simulate(self, cfg: Any, scenario: str, **kwargs: Any) -> Trace:
        self.calls.append((cfg, scenario, kwargs))
        if self.error is not None:
            raise self.error
        progress = kwargs.get("progress")
        if progress is not None:
            for fraction in (0.0, 0.5, 1.0):
                progress(fraction)
        self.last_trace = fake_trace(120, kwargs.get("seed", 0), scenario)
        return self.last_trace


@pytest.fixture
def fake_sim(monkeypatch: pytest.MonkeyPatch) -> FakeSimulation:
    fake = FakeSimulation()
    monkeypatch.setattr(cli_simulate, "simulation", fake)
    monkeypatch.setattr(demo, "simulation", fake)
    return fake


@pytest.fixture
def runner() -> CliRunner:
    return CliRunner()


# --------------------------------------------------------------------------------------------
# Group


def test_help_lists_commands(runner: CliRunner) -> None:
    result = runner.invoke(cli.main, ["--help"])
    assert result.exit_code == 0
    assert "simulate" in result.stdout
    assert "demo" in result.stdout


def test_version(runner: CliRunner) -> None:
    result = runner.invoke(cli.main, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.strip() == f"cutforce, version {cutforce.__version__}"


def test_python_m_cutforce_help() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "cutforce", "--help"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "simulate" in done.stdout


# --------------------------------------------------------------------------------------------
# simulate


@pytest.mark.parametrize("name", ["out.parquet", "out.csv"])
def test_simulate_writes_readable_trace(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path, name: str
) -> None:
    out = tmp_path / name
    args = ["simulate", "--preset", "paper2016", "--scenario", "sine-load"]
    args += ["--spindle-speed", "7000", "--duration", "0.5", "--run", "2", "--seed", "3"]
    args += ["--sine-frequency", "200", "-o", str(out)]
    result = runner.invoke(cli.main, args)
    assert result.exit_code == 0, result.output
    assert fake_sim.presets == ["paper2016"]
    (cfg, scenario, kwargs) = fake_sim.calls[0]
    assert cfg.name == "paper2016"
    assert scenario == "sine-load"
    progress = kwargs.pop("progress")
    assert callable(progress)
    assert kwargs == {
        "spindle_speed": 7000.0,
        "duration": 0.5,
        "run": 2,
        "seed": 3,
        "sine_frequency": 200.0,
    }
    read = load_trace(out)
    assert fake_sim.last_trace is not None
    np.testing.assert_array_equal(read.current, fake_sim.last_trace.current)
    assert read.meta.seed == 3
    assert "120 samples" in result.stdout
    assert "force_measured" in result.stdout
    assert result.stderr == ""  # no progress noise when not on a terminal


def test_simulate_leaves_unset_options_to_the_simulator(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path
) -> None:
    out = tmp_path / "idle.parquet"
    result = runner.invoke(
        cli.main, ["simulate", "--preset", "p", "--scenario", "idle", "-o", str(out)]
    )
    assert result.exit_code == 0, result.output
    assert set(fake_sim.calls[0][2]) == {"progress"}


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--scenario", "milling"], "Invalid value for '--scenario'"),
        (["--scenario", "cut", "--duration", "0"], "Invalid value for '--duration'"),
        (["--scenario", "cut", "--run", "0"], "Invalid value for '--run'"),
        (["--scenario", "cut", "--spindle-speed", "fast"], "Invalid value for '--spindle-speed'"),
    ],
)
def test_simulate_usage_errors_exit_2(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path, args: list[str], message: str
) -> None:
    out = tmp_path / "t.parquet"
    result = runner.invoke(cli.main, ["simulate", "--preset", "p", *args, "-o", str(out)])
    assert result.exit_code == 2
    assert message in result.stderr
    assert fake_sim.calls == []
    assert not out.exists()


def test_simulate_rejects_unknown_suffix_before_simulating(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path
) -> None:
    out = tmp_path / "t.txt"
    result = runner.invoke(
        cli.main, ["simulate", "--preset", "p", "--scenario", "cut", "-o", str(out)]
    )
    assert result.exit_code == 2
    assert "must end in .parquet or .csv" in result.stderr
    assert fake_sim.calls == []


def test_simulate_requires_output(runner: CliRunner, fake_sim: FakeSimulation) -> None:
    result = runner.invoke(cli.main, ["simulate", "--preset", "p", "--scenario", "cut"])
    assert result.exit_code == 2
    assert "Missing option '-o' / '--output'" in result.stderr


@pytest.mark.parametrize(
    "error",
    [ValueError("preset 'nope' not found\n  known: paper2016"), OSError("cannot read nope.toml")],
)
def test_simulate_failure_exits_1_with_one_line(
    runner: CliRunner, monkeypatch: pytest.MonkeyPatch, tmp_path: Path, error: Exception
) -> None:
    monkeypatch.setattr(cli_simulate, "simulation", FakeSimulation(error=error))
    out = tmp_path / "t.parquet"
    result = runner.invoke(
        cli.main, ["simulate", "--preset", "nope", "--scenario", "cut", "-o", str(out)]
    )
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0] == "error: " + " ".join(str(error).split())
    assert result.stdout == ""
    assert not out.exists()


def test_simulate_into_missing_directory_exits_1(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path
) -> None:
    out = tmp_path / "missing" / "t.parquet"
    result = runner.invoke(
        cli.main, ["simulate", "--preset", "p", "--scenario", "cut", "-o", str(out)]
    )
    assert result.exit_code == 1
    assert result.stderr.startswith("error: ")
    assert "does not exist" in result.stderr
    assert len(result.stderr.splitlines()) == 1


def test_long_error_message_stays_on_one_line(
    runner: CliRunner, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    message = "x" * 300 + " [red]not markup[/red]"
    monkeypatch.setattr(cli_simulate, "simulation", FakeSimulation(error=ValueError(message)))
    result = runner.invoke(
        cli.main, ["simulate", "--preset", "p", "--scenario", "cut", "-o", str(tmp_path / "t.csv")]
    )
    assert result.exit_code == 1
    assert result.stderr == f"error: {message}\n"


@pytest.mark.skipif(
    not hasattr(cutforce.simulation, "simulate"), reason="cutforce.simulation.simulate not yet"
)
def test_simulate_end_to_end_with_real_simulator(runner: CliRunner, tmp_path: Path) -> None:
    out = tmp_path / "cut.parquet"
    args = ["simulate", "--preset", "paper2016", "--scenario", "cut", "--spindle-speed", "7000"]
    args += ["--duration", "0.05", "--seed", "1", "-o", str(out)]
    result = runner.invoke(cli.main, args)
    assert result.exit_code == 0, result.output
    trace = load_trace(out)
    assert len(trace) > 1
    assert trace.meta.scenario == "cut"
    assert trace.meta.seed == 1
    # for a cut, --duration is the full-engagement time; ramps, entry and exit come on top
    window = trace.meta.extra["cut_window"]
    assert math.isclose(window[1] - window[0], 0.05, rel_tol=1e-9)
    assert trace.duration > window[1]
    assert np.all(np.diff(trace.time) > 0)
    assert f"{len(trace)} samples" in result.stdout


# --------------------------------------------------------------------------------------------
# demo


# The demo itself runs end to end in tests/test_demo.py; here only its error path.


def test_demo_failure_exits_1(
    runner: CliRunner, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    def no_preset(name: str) -> None:
        raise ValueError("no such preset")

    monkeypatch.setattr(demo, "simulation", SimpleNamespace(load_preset=no_preset))
    result = runner.invoke(cli.main, ["demo", "--out", str(tmp_path)])
    assert result.exit_code == 1
    assert result.stderr == "error: no such preset\n"


# --------------------------------------------------------------------------------------------
# Progress reporting


def test_progress_off_terminal_prints_quarters_only_for_long_runs() -> None:
    buffer = io.StringIO()
    console = Console(file=buffer, force_terminal=False)
    with TraceProgress(console, "sim", long_after=0.0) as progress:
        for fraction in (0.1, 0.3, 0.35, 0.6, float("nan"), 1.5):
            progress(fraction)
    assert buffer.getvalue().splitlines() == ["sim: 30%", "sim: 60%", "sim: 100%"]

    quiet = io.StringIO()
    with TraceProgress(Console(file=quiet, force_terminal=False), "sim") as progress:
        for fraction in np.linspace(0.0, 1.0, 11):
            progress(fraction)
    assert quiet.getvalue() == ""


def test_progress_on_terminal_draws_a_bar_and_clears_it() -> None:
    buffer = io.StringIO()
    console = Console(file=buffer, force_terminal=True, width=80)
    with TraceProgress(console, "sim") as progress:
        for fraction in (-0.2, 0.5, float("nan"), 1.0):
            progress(fraction)
        assert progress._progress is not None
        assert progress._progress.tasks[0].completed == 1.0
    assert progress._progress is None
    assert "sim" in buffer.getvalue()


# simulate: process scenarios (the real simulator, a short pass)


def test_simulate_breakage_scenario_writes_the_event_in_the_metadata(
    runner: CliRunner, tmp_path: Path
) -> None:
    out = tmp_path / "broken.parquet"
    args = ["simulate", "--preset", "paper2016", "--scenario", "breakage", "--spindle-speed",
            "7000", "--duration", "0.1", "--event-time", "0.25", "--flute", "1", "-o", str(out)]
    result = runner.invoke(cli.main, args)
    assert result.exit_code == 0, result.output
    trace = load_trace(out)
    assert trace.meta.scenario == "breakage"
    assert trace.meta.extra["events"] == [
        {"time": 0.25, "flute": 1, "kind": "breakage", "radius_loss": 0.0}]
    start, stop = trace.meta.extra["cut_window"]
    assert start < 0.25 < stop


def test_simulate_chipping_size_is_in_mm_and_params_reach_the_scenario(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path
) -> None:
    out = tmp_path / "chip.parquet"
    args = ["simulate", "--preset", "p", "--scenario", "chipping", "--spindle-speed", "7000",
            "--chip-size", "0.01", "--param", "depth=2e-3", "--param", "flute=1",
            "-o", str(out)]
    result = runner.invoke(cli.main, args)
    assert result.exit_code == 0, result.output
    assert fake_sim.calls[0][2]["scenario_params"] == {"depth": 2e-3, "flute": 1,
                                                       "radius_loss": 1e-5}


@pytest.mark.parametrize(("args", "message"), [
    (["--scenario", "cut", "--event-time", "0.2"], "takes no scenario parameters"),
    (["--scenario", "chipping", "--param", "depth"], "is not NAME=VALUE"),
])
def test_simulate_scenario_parameter_errors_exit_2(
    runner: CliRunner, fake_sim: FakeSimulation, tmp_path: Path, args: list[str], message: str
) -> None:
    out = tmp_path / "t.parquet"
    result = runner.invoke(cli.main, ["simulate", "--preset", "p", *args, "-o", str(out)])
    assert result.exit_code == 2
    assert message in result.stderr
    assert fake_sim.calls == []


def test_simulate_unknown_scenario_parameter_exits_1_naming_it(
    runner: CliRunner, tmp_path: Path
) -> None:
    out = tmp_path / "t.parquet"
    args = ["simulate", "--preset", "paper2016", "--scenario", "breakage", "--spindle-speed",
            "7000", "--param", "size=3", "-o", str(out)]
    result = runner.invoke(cli.main, args)
    assert result.exit_code == 1
    assert "has no parameter 'size'" in result.stderr
    assert not out.exists()
