"""The monitoring study on a stage-family member: the member's own stage, speeds and limits.

``cutforce study monitoring --preset family-0-1 --quick`` as a library call: the stage
identified by the validated model selection (as ``cutforce identify``), the member's
highest spindle speed (tooth pass 1.4 × its first resonance), overload limits from the
planned cut. The figures of the other members are in docs/monitoring.md.
"""

from __future__ import annotations

import pytest

from cutforce.simulation import load_preset
from cutforce.simulation.scenarios import scenario_plan
from cutforce.studies.common import identified_stage
from cutforce.studies.monitoring import monitoring_study, planned_force_limit
from cutforce.studies.monitoring_score import (
    breakage_table,
    chatter_table,
    false_alarms,
    teach_in_table,
)

MEMBER = "family-0-1"


@pytest.fixture(scope="module")
def study():
    config = load_preset(MEMBER)
    return monitoring_study(
        config, [max(config.cutting.spindle_speeds)], stage=identified_stage(config),
        normal_seconds=8.0, breakage_trials=2, chipping_trials=0, chip_trials=0,
        chatter_trials=1, wear_parts=0, seed=0, serial=True,
    )  # fmt: skip


def test_force_limit_is_six_times_the_planned_peak() -> None:
    # paper2016's slot plans 10.1 N: its limit stays the 60 N it always had
    paper = load_preset("paper2016")
    assert planned_force_limit(paper, scenario_plan(paper, "straight", 7000.0)) == 60.0
    member = load_preset("family-0-3")  # 4-flute 8 mm slot, 0.2 mm deep: 12.9 N planned
    assert planned_force_limit(member, scenario_plan(member, "straight", 4047.0)) == 77.0


def test_member_speed_and_limits_are_the_members(study) -> None:
    config = load_preset(MEMBER)
    assert study.speeds == (max(config.cutting.spindle_speeds),)
    straight = [r for r in study.records if r.program == "straight"]
    assert {r.force_limit for r in straight} == {98.0}


def test_breakage_found_without_alarms_before(study) -> None:
    (row,) = breakage_table(study)
    assert row["trials"] == 2
    assert row["detected"] == 2
    assert row["max_revolutions"] < 2.5
    assert row["early_alarms"] == 0


def test_no_alarm_on_normal_cutting(study) -> None:
    # with the rule-based identification and paper2016's 60 N limit this member's sibling
    # family-0-3 raised kilonewton overloads at the start of every feed
    fa = false_alarms(study)
    assert fa["hours"] > 20.0 / 3600
    assert fa["alarms"] == 0, fa["events"]


def test_chatter_found(study) -> None:
    (row,) = chatter_table(study)
    assert row["truth_chattered"] == 1
    assert row["detected"] == 1
    assert row["max_frequency_error"] < 0.05
    assert row["stable_chatter_alarms"] == 0


def test_teach_in_checks(study) -> None:
    found = {r["label"]: r["found"] for r in teach_in_table(study)}
    assert found == {"missing-tool": True, "deep": True, "overload": True}
