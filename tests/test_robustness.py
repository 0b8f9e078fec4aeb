"""The robustness study on a small slice of the stage family: the whole chain, both ways."""

from __future__ import annotations

import json
import math

import numpy as np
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
    # the Kalman cases say what the fall-back compared, and it ran the smaller one (or,
    # without a comparison, MEDOB for an undetermined split or lag)
    for r in result.records:
        if r.method == "medob":
            assert r.force_free == {}
        elif r.force_free:
            assert set(r.force_free) == {"kalman", "medob"}
            assert r.estimator == min(r.force_free, key=r.force_free.__getitem__)
        else:
            assert r.estimator == "medob"


def test_member_record_carries_identification_against_truth(result) -> None:
    (member,) = result.members
    assert set(member.lumped) == set(LUMPED) == set(member.truth) == set(member.uncertainties)
    assert member.model
    assert member.reason
    covered = member.covered()
    assert set(covered) == set(LUMPED)
    assert result.coverage()["all"] == pytest.approx(sum(covered.values()) / len(covered))
    # the coverage without the parameters whose σ exceeds half their value
    sharp = member.determined()
    assert sharp == {k: member.uncertainties[k] <= 0.5 * abs(member.lumped[k]) for k in LUMPED}
    det = result.determined_coverage()
    assert det["parameters"] == len(LUMPED)
    assert det["determined"] == sum(sharp.values())
    hits = [covered[k] for k in LUMPED if sharp[k]]
    assert det["coverage"] == pytest.approx(np.mean(hits) if hits else np.nan, nan_ok=True)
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


def test_study_robustness_command_prints_the_table_and_json(result, monkeypatch) -> None:
    from click.testing import CliRunner

    from cutforce import cli
    from cutforce.studies import robustness

    calls = []

    def study(n_stages, seed, **kwargs):
        calls.append((n_stages, seed, kwargs))
        return result

    monkeypatch.setattr(robustness, "robustness_study", study)
    runner = CliRunner()
    out = runner.invoke(cli.main, ["study", "robustness", "--stages", "3", "--seed", "7",
                                   "--first", "2", "--duration", "0.2", "--fractional-delay",
                                   "--json"])
    assert out.exit_code == 0, out.output + out.stderr
    (n, seed, kwargs) = calls[0]
    assert (n, seed) == (3, 7)
    assert kwargs["first_member"] == 2
    assert kwargs["cut_duration"] == 0.2
    assert kwargs["fractional_delay"] is True
    data = json.loads(out.stdout)
    assert len(data["cases"]) == len(result.records)
    assert data["members"][0]["member"] == "family-0-2"
    summary = data["summary"]
    assert summary["targets"] == pytest.approx(result.targets())
    assert summary["ratio"]["medob"]["median"] == pytest.approx(
        result.ratio_distribution("medob")["median"])
    assert summary["coverage_2sigma"]["all"] == pytest.approx(result.coverage()["all"])

    table = runner.invoke(cli.main, ["study", "robustness", "--stages", "1"])
    assert table.exit_code == 0, table.output + table.stderr
    assert calls[-1][0] == 1
    assert calls[-1][2]["fractional_delay"] is False
    assert "identified / reference" in table.stdout
    assert "targets (issue 11)" in table.stdout
    for r in result.records:
        assert f"{r.error_identified:.2f} / {r.error_reference:.2f}" in table.stdout
    median = result.ratio_distribution("medob")["median"]
    assert f"{median:.2f}" in table.stdout


def test_study_robustness_command_refuses_bad_options() -> None:
    from click.testing import CliRunner

    from cutforce import cli

    out = CliRunner().invoke(cli.main, ["study", "robustness", "--stages", "0"])
    assert out.exit_code == 2
    assert "--stages" in out.stderr
