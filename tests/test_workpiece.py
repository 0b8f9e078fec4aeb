"""Where the workpiece is clamped: the user's word for the Kalman observer's load site.

family-0-26 is motor | table | top with the cutting force on the top; its sweep identifies a
3-mass chain whose third mass lies beyond the linear encoder's element. Neither the sweep
nor a cut can tell where a force beyond the table acts (docs/calibration.md, step 4b), so
the verdict warns until the user says it, and ``--workpiece outermost`` must bring the
Kalman estimate closer to the simulator's true force (scored here only).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cutforce.estimation import DISCARD_RUNS, EstimatorSettings, build_friction_map
from cutforce.evaluation import error_std
from cutforce.identification import read_stage_file
from cutforce.identification.select import identify_stage
from cutforce.identification.stage_file import save_identification
from cutforce.identification.verdict import verdict
from cutforce.observers import make_observer
from cutforce.simulation import catalog_machine, load_preset, simulate
from cutforce.studies.common import IDLE_RUNS
from cutforce.studies.robustness import comparison_cutoff


@pytest.fixture(scope="module")
def member():
    config = load_preset("family-0-26")
    ident = identify_stage(simulate(config, "sweep", seed=0).without_truth(),
                           catalog_machine(config))  # fmt: skip
    return config, ident


def test_the_verdict_asks_where_the_workpiece_is(member) -> None:
    config, ident = member
    assert ident.fit.model == "chain"
    assert ident.fit.n_masses - 1 - ident.fit.table_index == 1  # one mass beyond the table
    assert config.plant.chain().load_index == 2  # the truth: the cut is on the top
    warned = {w.code: w.message for w in verdict(ident).warnings}
    # the outer mass is named, for the user to compare with the fixture and workpiece
    named = re.search(r"outermost ([0-9.]+) kg", warned["workpiece-site"])
    assert named is not None
    top = config.plant.chain().elements[-1].inertia  # the truth: 13.4 kg
    assert float(named.group(1)) == pytest.approx(top, rel=0.1)
    for stated in ("table", "outermost"):
        assert "workpiece-site" not in verdict(ident, workpiece=stated).codes()


def test_the_stage_file_carries_the_site_and_refuses_another(tmp_path: Path, member) -> None:
    config, ident = member
    machine = catalog_machine(config)
    unstated = read_stage_file(save_identification(ident, tmp_path / "a.toml"), machine)
    assert unstated.observer_stage("kalman").chain.load_index == ident.fit.table_index
    outer = read_stage_file(save_identification(ident, tmp_path / "b.toml",
                                                workpiece="outermost"), machine)  # fmt: skip
    assert outer.observer_stage("kalman").chain.load_index == ident.fit.n_masses - 1
    bad = tmp_path / "c.toml"
    bad.write_text((tmp_path / "b.toml").read_text().replace('"outermost"', '"spindle"'))
    with pytest.raises(ValueError, match=re.escape(f"{bad}: identification.workpiece")):
        read_stage_file(bad, machine)


def test_the_kalman_estimate_follows_the_workpiece(tmp_path: Path, member) -> None:
    # the study's member measured 2.51 N (table) against 1.31 N (outermost) above the
    # resonance; this sweep and cut are the simulator's defaults
    config, ident = member
    machine = catalog_machine(config)
    path = save_identification(ident, tmp_path / "b.toml", workpiece="outermost")
    outer = read_stage_file(path, machine).observer_stage("kalman")
    table = outer.replace(chain=outer.chain.with_workpiece("table"))
    speed = max(config.cutting.spindle_speeds)
    idle = [simulate(config, "idle", spindle_speed=speed, run=k, duration=0.4,
                     seed=k).without_truth() for k in range(1, IDLE_RUNS + 1)]  # fmt: skip
    cut = simulate(config, "cut", spindle_speed=speed, run=IDLE_RUNS + 1, duration=0.4, seed=9)
    cutoff = comparison_cutoff(speed / 60.0 * config.cutting.flutes)
    settings = EstimatorSettings.for_machine(machine, "kalman", True)
    errors = {}
    for name, stage in (("table", table), ("outermost", outer)):
        options = {**settings.observer_options(), "chain": stage.chain}
        fmap = build_friction_map(idle, stage, settings, discard=DISCARD_RUNS, chain=stage.chain)
        observer = make_observer("kalman", stage, friction=fmap,
                                 sample_period=cut.sample_period, **options)  # fmt: skip
        errors[name] = error_std(observer.estimate(cut.without_truth()),
                                 tuple(cut.meta.extra["cut_window"]), cutoff=cutoff)  # fmt: skip
    assert errors["outermost"] < 0.8 * errors["table"], errors
