"""The monitoring study, small: one speed through the whole user chain (the full study is
``cutforce study monitoring``, see the report)."""

from __future__ import annotations

import json

import pytest

from cutforce.simulation import load_preset
from cutforce.studies.common import identified_stage
from cutforce.studies.monitoring import monitoring_study
from cutforce.studies.monitoring_score import (
    breakage_table,
    chatter_table,
    false_alarms,
    format_report,
    teach_in_table,
    wear_table,
)


@pytest.fixture(scope="module")
def study():
    # 12 000 min⁻¹: the shortest trajectories; the stage identified from a simulated sweep,
    # as a user would (with the nominal stage the estimate is too noisy at this speed for
    # the tooth monitors to arm)
    config = load_preset("paper2016")
    return monitoring_study(
        config, [12000.0], stage=identified_stage(config), normal_seconds=8.0,
        breakage_trials=2, chipping_trials=0, chip_trials=0, chatter_trials=1, wear_parts=3,
        seed=1, serial=True,
    )  # fmt: skip


def test_breakage_found_within_two_revolutions_and_a_half(study) -> None:
    # a tooth or pattern decision waits one revolution for the flute's next tooth to confirm
    # it (a broken flute stays broken): 1.5 revolutions before that confirmation, 2.5 with it
    (row,) = breakage_table(study)
    assert row["trials"] == 2
    assert row["detected"] == 2
    assert row["max_revolutions"] < 2.5
    assert row["early_alarms"] == 0


def test_no_alarm_on_normal_cutting(study) -> None:
    fa = false_alarms(study)
    assert fa["hours"] > 6.0 / 3600  # the legitimate programs were cut
    assert fa["alarms"] == 0, fa["events"]


def test_chatter_found_at_its_frequency(study) -> None:
    (row,) = chatter_table(study)
    assert row["truth_chattered"] == 1
    assert row["detected"] == 1
    assert row["max_frequency_error"] < 0.02
    assert row["stable_chatter_alarms"] == 0


def test_teach_in_finds_missing_tool_deeper_cut_and_overload(study) -> None:
    found = {r["label"]: r["found"] for r in teach_in_table(study)}
    assert found == {"missing-tool": True, "deep": True, "overload": True}
    wear = [r for r in wear_table(study) if not r["teach"]]
    assert len(wear) == 3


def test_records_serialise_and_the_report_reads(study) -> None:
    json.dumps([r.to_dict() for r in study.records])
    text = format_report(study)
    for heading in ("Breakage", "Normal cutting", "Chatter", "Teach-in checks", "Wear series"):
        assert heading in text


def test_the_study_command_quick_prints_the_report() -> None:
    from click.testing import CliRunner

    from cutforce import cli

    result = CliRunner().invoke(cli.main, ["study", "monitoring", "--quick", "--seed", "1"])
    assert result.exit_code == 0, result.output + result.stderr
    assert "Monitoring study: preset paper2016, estimator kalman" in result.stdout
    assert "| 12000 |" in result.stdout
    assert "Teach-in checks:" in result.stdout
