"""Batches on dask.distributed: a LocalCluster gives the same results as a serial run.

One LocalCluster (2 worker processes) serves the whole module: starting one costs seconds.
The default path of ``cutforce estimate`` (a LocalCluster per call) is run on it too, by
handing that cluster to :func:`cutforce.batch.map_tasks` in place of a new one.
"""

from __future__ import annotations

import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from cutforce import batch, cli, estimation
from cutforce.friction import save_friction
from cutforce.identification import identify, load_stage, save_stage
from cutforce.io import save_trace
from cutforce.machine import load_machine
from cutforce.simulation import load_preset, simulate

MACHINE = """[drive]
torque_constant = 0.40
screw_lead = 0.005
current_loop_bandwidth = 4000.0
[signals]
sample_period = 50e-6
"""


def spectrum(seed: int) -> np.ndarray:
    """A task with enough floating point in it to tell any difference."""
    x = np.random.default_rng(seed).normal(size=4096)
    return np.abs(np.fft.rfft(np.cumsum(x))) ** 0.5


def negative_refused(value: int) -> int:
    if value < 0:
        raise ValueError(f"item {value} refused")
    return 2 * value


@pytest.fixture(scope="module")
def cluster():
    cluster = batch.local_cluster(2)
    yield cluster
    cluster.close()


@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> SimpleNamespace:
    """Machine and stage files, a MEDOB friction map and three cutting traces (Parquet)."""
    root = tmp_path_factory.mktemp("batch")
    cfg = load_preset("paper2016")
    machine_path = root / "machine.toml"
    machine_path.write_text(MACHINE)
    machine = load_machine(machine_path)
    sweep = simulate(cfg, "sweep", seed=3, duration=4.0).without_truth()
    stage_path = save_stage(identify(sweep, machine), root / "stage.toml")
    stage = load_stage(stage_path, machine)
    idle = [simulate(cfg, "idle", spindle_speed=7000.0, run=k, seed=200 + k, duration=0.2)
            .without_truth() for k in range(1, 6)]
    settings = estimation.EstimatorSettings.for_machine(machine, "medob", True)
    fmap = estimation.build_friction_map(idle, stage, settings)
    friction = save_friction(fmap, root / "friction.parquet")
    cuts = [save_trace(simulate(cfg, "cut", spindle_speed=7000.0, run=6, seed=300 + k,
                                duration=0.2), root / f"cut{k}.parquet") for k in range(3)]
    return SimpleNamespace(root=root, machine=machine_path, stage=stage_path,
                           friction=friction, cuts=cuts)


def estimate(files: SimpleNamespace, out: Path, *extra: object, inputs=None) -> object:
    args = ["estimate", *(inputs or files.cuts), "--machine", files.machine, "--stage",
            files.stage, "--friction", files.friction, *extra, "-o", out]
    return CliRunner(env={"COLUMNS": "400"}).invoke(cli.main, [str(a) for a in args])


def summary_rows(output: str) -> list[list[str]]:
    """Cells of the summary table's rows, without the output column."""
    rows = [line.split("│")[1:-2] for line in output.splitlines() if ".parquet │" in line]
    return [[cell.strip() for cell in row] for row in rows]


# -- the cluster ---------------------------------------------------------------------------------


def test_local_cluster_is_processes_without_dashboard(cluster):
    assert len(cluster.workers) == 2
    assert {type(w).__name__ for w in cluster.workers.values()} == {"Nanny"}
    assert "distributed.dashboard.scheduler" not in sys.modules
    assert ":8787" not in cluster.dashboard_link  # the leftover HTTP endpoint: a free port


def test_map_tasks_on_the_cluster_equals_serial_bit_for_bit(cluster):
    seeds = list(range(7))
    serial = batch.map_tasks(spectrum, seeds, serial=True)
    fractions: list[float] = []
    distributed = batch.map_tasks(spectrum, seeds, cluster.scheduler_address,
                                  progress=fractions.append)
    assert len(distributed) == len(seeds)
    for a, b in zip(serial, distributed, strict=True):
        assert a.tobytes() == b.tobytes()
    assert fractions == sorted(fractions)
    assert fractions[-1] == 1.0
    assert len(fractions) == len(seeds)


@pytest.mark.parametrize("where", ["serial", "cluster"])
def test_map_tasks_failures(cluster, where):
    kwargs = {"serial": True} if where == "serial" else {"scheduler": cluster.scheduler_address}
    results = batch.map_tasks(negative_refused, [1, -1, 3], return_exceptions=True, **kwargs)
    assert results[0] == 2
    assert results[2] == 6
    assert isinstance(results[1], ValueError)
    assert str(results[1]) == "item -1 refused"
    with pytest.raises(ValueError, match="item -1 refused"):
        batch.map_tasks(negative_refused, [1, -1, 3], **kwargs)


def test_map_tasks_arguments(monkeypatch):
    with pytest.raises(ValueError, match="serial=True runs without dask"):
        batch.map_tasks(abs, [1], "tcp://127.0.0.1:1", serial=True)
    with pytest.raises(ValueError, match="n_workers must be >= 1"):
        batch.map_tasks(abs, [1, 2], n_workers=0)
    assert batch.map_tasks(abs, []) == []
    # one task (or one core) needs no cluster: it runs here
    monkeypatch.setattr(batch, "local_cluster", lambda n: pytest.fail("no cluster needed"))
    assert batch.map_tasks(abs, [-4]) == [4]
    monkeypatch.setattr(batch, "CONNECT_TIMEOUT", 0.5)
    with pytest.raises(OSError, match=r"cannot connect to the dask scheduler at tcp://127\.0"):
        batch.map_tasks(abs, [1, 2], "tcp://127.0.0.1:1")


# -- cutforce estimate on the cluster ------------------------------------------------------------


class _SharedCluster:
    """Stands in for a new LocalCluster: the module's, not closed after the call."""

    def __init__(self, cluster) -> None:
        self.scheduler_address = cluster.scheduler_address
        self.requested: list[int] = []

    def __call__(self, n_workers: int) -> _SharedCluster:
        self.requested.append(n_workers)
        return self

    def close(self) -> None:
        pass


def test_estimate_on_a_cluster_equals_serial(cluster, files, tmp_path, monkeypatch):
    serial = estimate(files, tmp_path / "serial", "--serial")
    assert serial.exit_code == 0, serial.stderr
    on_address = estimate(files, tmp_path / "address", "--scheduler", cluster.scheduler_address)
    assert on_address.exit_code == 0, on_address.stderr
    shared = _SharedCluster(cluster)
    monkeypatch.setattr(batch, "local_cluster", shared)
    default = estimate(files, tmp_path / "default")
    assert default.exit_code == 0, default.stderr
    assert shared.requested == [min(3, batch.available_cores())]
    names = sorted(f"{p.stem}.force.parquet" for p in files.cuts)
    for folder in ("serial", "address", "default"):
        assert sorted(p.name for p in (tmp_path / folder).iterdir()) == names
    for name in names:
        reference = (tmp_path / "serial" / name).read_bytes()
        assert (tmp_path / "address" / name).read_bytes() == reference
        assert (tmp_path / "default" / name).read_bytes() == reference
    # the summary tables agree too (the dask run reports what the serial run does)
    assert summary_rows(on_address.output) == summary_rows(serial.output)
    assert len(summary_rows(serial.output)) == 3


def test_estimate_on_a_cluster_reports_a_bad_input(cluster, files, tmp_path):
    missing = files.root / "missing.parquet"
    result = estimate(files, tmp_path / "out", "--scheduler", cluster.scheduler_address,
                      inputs=[files.cuts[0], missing])
    assert result.exit_code == 1
    lines = result.stderr.splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("error: ")
    assert "missing.parquet: no such file" in lines[0]
    assert [p.name for p in (tmp_path / "out").iterdir()] == ["cut0.force.parquet"]
