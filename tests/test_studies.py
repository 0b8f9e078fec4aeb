"""End-to-end studies with the paper's measured targets (Fig. 4 and Fig. 19).

Targets (paper Sections 3 and 5.3, our issue 3 part 5):
- bandwidth on ``ideal``: MEDOB within 0.5 dB and 5° of its design response over
  10–1000 Hz; DOB more than 3 dB off somewhere near the resonance (350–450 Hz);
- spindle sweep on ``paper2016``: MEDOB (lag-compensated) error std < 5 N up to
  10 000 min⁻¹; MEDOB better than DOB and thrust from 7000 min⁻¹ up; lag compensation
  lowers the MEDOB error at every speed up to 10 000 min⁻¹.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from click.testing import CliRunner

from cutforce.cli import main
from cutforce.estimation import friction as friction_module
from cutforce.estimation.estimator import StreamingEstimator
from cutforce.simulation import load_preset, nominal_stage
from cutforce.studies import (
    BandwidthResult,
    SpindleSweepResult,
    bandwidth_study,
    identified_stage,
    run_seed,
    sine_phasor,
    spindle_sweep_study,
)

#: 8 frequencies over 10–1000 Hz, three of them around the 400 Hz resonance of ``ideal``
BANDWIDTH_FREQUENCIES = (10.0, 30.0, 100.0, 200.0, 350.0, 400.0, 450.0, 1000.0)
#: reduced but honest sweep: the two slow speeds (1000: speed ripple from the cut), and the
#: three the paper discusses
SWEEP_SPEEDS = (1000.0, 2000.0, 7000.0, 10000.0, 12000.0)
SWEEP_DURATION = 0.3  # s of full engagement per run (preset: 1 s)


@pytest.fixture(scope="module", params=["nominal", "identified"])
def bandwidth(request) -> BandwidthResult:
    # ideal's nominal values equal its plant (the paper's Section 3: no parameter error);
    # the identified stage runs the whole chain: simulated sweep → identify → estimate
    cfg = load_preset("ideal")
    stage = identified_stage(cfg, seed=0) if request.param == "identified" else None
    return bandwidth_study(cfg, BANDWIDTH_FREQUENCIES, stage=stage)


#: stage source of each sweep fixture instance (the Kalman targets need the identified chain)
SWEEP_STAGES: dict[int, str] = {}


@pytest.fixture(scope="module", params=["nominal", "identified"])
def sweep(request) -> SpindleSweepResult:
    # the targets hold with the preset's data-sheet values and with the stage identified
    # from a simulated sweep (auto model: the 4-mass chain, lumped for the observers)
    cfg = load_preset("paper2016")
    stage = identified_stage(cfg, seed=0) if request.param == "identified" else None
    result = spindle_sweep_study(
        cfg, SWEEP_SPEEDS, stage=stage, cut_duration=SWEEP_DURATION, seed=0
    )
    SWEEP_STAGES[id(result)] = request.param
    return result


# -- analytic pieces ---------------------------------------------------------------------


def test_sine_phasor_recovers_amplitude_phase_and_ignores_offset():
    t = np.arange(4000) * 50e-6
    x = 3.0 * np.cos(2 * np.pi * 120.0 * t + 0.4) + 1.5
    p = sine_phasor(t, x, 120.0)
    assert abs(p) == pytest.approx(3.0, rel=1e-9)
    assert math.atan2(p.imag, p.real) == pytest.approx(0.4, abs=1e-9)


def test_run_seeds_are_distinct_and_independent_of_the_speed_list():
    seeds = {run_seed(0, n, k) for n in (1000, 2000, 12000) for k in range(1, 7)}
    assert len(seeds) == 18
    assert run_seed(3, 7000, 2) == run_seed(3, 7000.0, 2)
    with pytest.raises(ValueError, match=r"run must lie in 1\.\.9"):
        run_seed(0, 1000, 10)


def test_lag_compensation_follows_what_the_stage_knows():
    assert not nominal_stage(load_preset("ideal")).has_lags
    assert nominal_stage(load_preset("paper2016")).has_lags


# -- bandwidth (paper Fig. 4) ------------------------------------------------------------


def test_bandwidth_has_one_record_per_method_and_frequency(bandwidth):
    assert bandwidth.methods == ("dob", "medob", "kalman")
    assert len(bandwidth.records) == 3 * len(BANDWIDTH_FREQUENCIES)
    np.testing.assert_allclose(bandwidth.frequencies, BANDWIDTH_FREQUENCIES)
    # ideal has no lags: its nominal stage knows none; the validated identification fits an
    # extra lag and dead times to every sweep and finds them below a microsecond here (a
    # fiftieth of a sample), so the compensation the study then switches on changes nothing
    # the MEDOB test below could see
    if "identified" not in bandwidth.stage_source:
        assert bandwidth.lag_compensation is False
    assert all(r.applied_amplitude == pytest.approx(10.0, rel=1e-6) for r in bandwidth.records)


def test_the_identified_lags_of_ideal_are_below_a_microsecond() -> None:
    stage = identified_stage(load_preset("ideal"), seed=0)
    lags = [1.0 / stage.omega_cc, 1.0 / stage.omega_comp, stage.motor_dead_time,
            stage.table_dead_time]  # fmt: skip
    assert max(lags) < 1e-6, lags


def test_medob_follows_its_design_response_from_10_to_1000_hz(bandwidth):
    db, deg = bandwidth.max_deviation("medob", 10.0, 1000.0)
    assert db < 0.5, f"MEDOB deviates {db:.3f} dB from its design response"
    assert deg < 5.0, f"MEDOB deviates {deg:.2f} deg from its design response"


def test_dob_breaks_down_near_the_resonance(bandwidth):
    db, _ = bandwidth.max_deviation("dob", 350.0, 450.0)
    assert db > 3.0, f"DOB deviates only {db:.2f} dB near the resonance"


def test_dob_and_medob_agree_at_low_frequency(bandwidth):
    # paper: "nearly equal to the applied forces at frequencies from 10 to 50 Hz"
    for method in ("dob", "medob"):
        (low,) = [r for r in bandwidth.for_method(method) if r.frequency == 10.0]
        assert abs(low.amplitude_db) < 0.1


# -- spindle sweep (paper Figs. 12-19) ---------------------------------------------------


def test_sweep_has_one_record_per_speed_lag_setting_and_method(sweep):
    assert sweep.spindle_speeds == SWEEP_SPEEDS
    assert len(sweep.records) == len(SWEEP_SPEEDS) * 2 * 4
    for r in sweep.records:
        assert len(r.friction_deviation) == 5
        assert np.isfinite(r.error_std)
        assert r.reference_std > 1.0
        assert r.cut_window[1] - r.cut_window[0] == pytest.approx(SWEEP_DURATION)
    assert sweep.record(7000, "medob").tooth_pass_frequency == pytest.approx(7000 / 60 * 2)


def test_medob_error_below_5_newton_up_to_10000(sweep):
    errors = {n: sweep.error(n, "medob", True) for n in SWEEP_SPEEDS if n <= 10000}
    assert all(e < 5.0 for e in errors.values()), errors


def test_medob_beats_dob_and_thrust_from_7000_up(sweep):
    for n in (s for s in SWEEP_SPEEDS if s >= 7000):
        medob = sweep.error(n, "medob", True)
        others = {m: sweep.error(n, m, True) for m in ("dob", "thrust")}
        assert all(medob < e for e in others.values()), (n, medob, others)


def test_kalman_within_2_newton_everywhere_and_beats_medob_at_10000_and_12000(sweep):
    # issue 6 targets; on the nominal stage the observer has only the dual-inertia chain,
    # so the targets are asserted for the identified (4-mass chain) stage only
    if SWEEP_STAGES[id(sweep)] != "identified":
        pytest.skip("the Kalman targets are for the identified N-mass chain")
    errors = {n: sweep.error(n, "kalman", True) for n in SWEEP_SPEEDS}
    assert all(e <= 2.0 for e in errors.values()), errors
    for n in (10000.0, 12000.0):
        assert errors[n] < sweep.error(n, "medob", True), (n, errors[n])


def test_lag_compensation_lowers_the_medob_error_up_to_10000(sweep):
    for n in (s for s in SWEEP_SPEEDS if s <= 10000):
        assert sweep.error(n, "medob", True) < sweep.error(n, "medob", False), n


def test_studies_use_the_given_stage_and_never_see_the_true_force(monkeypatch):
    seen = []
    original_run = friction_module._IdleRun.__init__
    original_estimate = StreamingEstimator.process

    def guarded_run(self, source):
        seen.append(getattr(source, "force_true", None) is None)
        return original_run(self, source)

    def guarded_estimate(self, chunk):
        seen.append(chunk.force_true is None)
        return original_estimate(self, chunk)

    monkeypatch.setattr(friction_module._IdleRun, "__init__", guarded_run)
    monkeypatch.setattr(StreamingEstimator, "process", guarded_estimate)
    cfg = load_preset("paper2016")
    good = spindle_sweep_study(cfg, [7000.0], methods=["medob"], cut_duration=0.2)
    wrong = nominal_stage(cfg).replace(table_mass=2.0 * cfg.nominal.table_mass, source="wrong")
    bad = spindle_sweep_study(cfg, [7000.0], methods=["medob"], cut_duration=0.2, stage=wrong)
    assert seen
    assert all(seen)
    assert bad.stage_source == "wrong"
    assert bad.error(7000, "medob") > 1.5 * good.error(7000, "medob")


def test_sweep_refuses_bad_speeds():
    with pytest.raises(ValueError, match="positive"):
        spindle_sweep_study("paper2016", [0.0])


# -- command line ------------------------------------------------------------------------


@pytest.mark.parametrize("args", [["study"], ["study", "bandwidth"], ["study", "spindle-sweep"]])
def test_study_help(args):
    result = CliRunner().invoke(main, [*args, "--help"])
    assert result.exit_code == 0, result.output
    assert "Usage" in result.output


def test_cli_bandwidth_json_has_one_record_per_case():
    result = CliRunner().invoke(main, ["study", "bandwidth", "--frequencies", "10,400", "--json"])
    assert result.exit_code == 0, result.output
    records = json.loads(result.stdout)
    assert len(records) == 6
    assert {(r["method"], r["frequency"]) for r in records} == {
        (m, f) for m in ("dob", "medob", "kalman") for f in (10.0, 400.0)
    }
    assert all(
        {"amplitude_db", "phase", "deviation_db", "deviation_phase"} <= r.keys() for r in records
    )


def test_cli_spindle_sweep_json_and_table():
    args = ["study", "spindle-sweep", "--speeds", "7000", "--duration", "0.2"]
    result = CliRunner().invoke(main, [*args, "--json"])
    assert result.exit_code == 0, result.output
    records = json.loads(result.stdout)
    assert len(records) == 8
    assert {(r["method"], r["lag_compensation"]) for r in records} == {
        (m, lag) for m in ("thrust", "dob", "medob", "kalman") for lag in (False, True)
    }
    assert all(r["spindle_speed"] == 7000.0 and r["error_std"] > 0 for r in records)
    table = CliRunner().invoke(main, args)
    assert table.exit_code == 0, table.output
    assert "7000" in table.stdout
    assert "medob" in table.stdout


def test_cli_rejects_bad_numbers():
    result = CliRunner().invoke(main, ["study", "spindle-sweep", "--speeds", "7000,abc"])
    assert result.exit_code == 2
    assert "not a number" in result.output


def test_strict_scoring_counts_the_observer_lpf_lag_as_error():
    # the paper's literal procedure (400 Hz filter on both, nothing else) scores the
    # observer LPF's phase lag at the tooth-pass frequency as error: never better
    common = {"methods": ["medob"], "cut_duration": 0.3, "seed": 0}
    matched = spindle_sweep_study("paper2016", [10000.0], **common)
    strict = spindle_sweep_study("paper2016", [10000.0], match_lpf=False, **common)
    m, s = matched.error(10000.0, "medob", True), strict.error(10000.0, "medob", True)
    assert s > m
    assert s < 5.0  # the paper's target still holds under its own procedure
