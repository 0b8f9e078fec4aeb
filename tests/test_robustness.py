"""The robustness study on a small slice of the stage family: the whole chain, both ways."""

from __future__ import annotations

import json
import math

import pytest

from cutforce.identification.select import LUMPED
from cutforce.studies.robustness import (
    ROBUSTNESS_METHODS,
    SPEED_LABELS,
    comparison_cutoff,
    robustness_study,
)


@pytest.fixture(scope="module")
def result():
    return robustness_study(1, seed=0, first_member=2, cut_duration=0.15, serial=True)


def test_every_member_speed_and_method_is_scored_both_ways(result) -> None:
    assert not result.failures
    assert len(result.records) == len(SPEED_LABELS) * len(ROBUSTNESS_METHODS)
    assert {r.speed_label for r in result.records} == set(SPEED_LABELS)
    for r in result.records:
        assert r.member == "family-0-2"
        assert math.isfinite(r.error_identified)
        assert math.isfinite(r.error_reference)
        assert r.error_identified > 0
        assert r.error_reference > 0
        assert r.comparison_cutoff == comparison_cutoff(r.tooth_pass_frequency)
        assert r.ratio == pytest.approx(r.error_identified / r.error_reference)
    speeds = sorted({r.tooth_pass_frequency / r.first_resonance for r in result.records})
    assert speeds == pytest.approx([0.35, 0.8, 1.0, 1.4], rel=0.02)


def test_member_record_carries_identification_against_truth(result) -> None:
    (member,) = result.members
    assert set(member.lumped) == set(LUMPED) == set(member.truth) == set(member.uncertainties)
    assert member.model
    assert member.reason
    covered = member.covered()
    assert set(covered) == set(LUMPED)
    assert result.coverage()["all"] == pytest.approx(sum(covered.values()) / len(covered))
    assert member.calibration["chosen"]


def test_result_summaries_and_records_are_json(result) -> None:
    records = result.to_records()
    assert len(records) == len(result.records)
    text = json.dumps(records)
    assert json.loads(text)[0]["study"] == "robustness"
    dist = result.ratio_distribution("medob")
    assert dist["min"] <= dist["median"] <= dist["max"]
    targets = result.targets()
    assert set(targets) >= {"medob_ratio_median", "kalman_minus_medob_max", "coverage_2sigma"}
    assert targets["failed_members"] == 0


def test_study_rejects_bad_requests() -> None:
    with pytest.raises(ValueError, match="n_stages must be >= 1"):
        robustness_study(0)
    with pytest.raises(ValueError, match="unknown methods"):
        robustness_study(1, methods=("dob",))
