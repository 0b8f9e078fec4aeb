"""What the robustness study's MEDOB misses cost in timing (docs/calibration.md, step 4c).

For the cases of ``cutforce study robustness --stages 30 --seed 0`` where MEDOB with
identified (calibrated) parameters misses its target, rebuild that case exactly as the study
does (the same sweep, idling runs and cut, seeds and options) and score MEDOB

* as identified and calibrated (the study's figure),
* with the true dead times, then the true lag and dead times, put into the identified stage,
* shifted in time by the delay that minimises its error (a fractional shift of the whole
  estimate: what no force-free record can decide),

against the reference (the true lumped parameters), also at its best shift. The truth is used
here to explain a figure, never by an estimator. One BLAS thread, as the study's workers::

    OPENBLAS_NUM_THREADS=1 python docs/timing_split.py [MEMBER:SPEED ...]
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import scipy.optimize

from cutforce.estimation.calibration import calibrate_observer
from cutforce.evaluation.metrics import error_std
from cutforce.identification.select import identify_stage
from cutforce.simulation import catalog_machine, load_preset, simulate
from cutforce.studies import robustness as rb  # the study's own seeds and settings
from cutforce.studies.reference import reference_stage

#: The MEDOB cases beyond target in the study on the sessions' machine (member: speed).
MISSES = ("family-0-8:8656", "family-0-8:12118", "family-0-14:8458", "family-0-16:8487",
          "family-0-20:1201", "family-0-20:3431", "family-0-20:4804",
          "family-0-25:7031")
LAG = ("omega_cc", "omega_comp", "comp_order", "comp_damping")
DEAD = ("current_dead_time", "motor_dead_time", "table_dead_time")
MAX_SHIFT = 400e-6  # [s]


def shifted(estimate, delay: float):
    """Return the estimate with its valid stretch delayed by ``delay`` [s] (phase ramp)."""
    idx = np.flatnonzero(estimate.valid)
    lo, hi = idx[0], idx[-1] + 1
    seg = estimate.force[lo:hi]
    f = np.fft.rfftfreq(seg.size, estimate.sample_period)
    force = estimate.force.copy()
    force[lo:hi] = np.fft.irfft(np.fft.rfft(seg - seg.mean()) * np.exp(-2j * np.pi * f * delay),
                                seg.size) + seg.mean()  # fmt: skip
    return dataclasses.replace(estimate, force=force)


def main(cases: list[str]) -> None:
    """Print the table for ``cases`` (``MEMBER:SPEED``)."""
    print("| member | speed [min⁻¹] | identified | true dead times | true lag and dead times"
          " | best shift [µs] | shifted | reference | reference shifted |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for case in cases:
        member, speed_text = case.split(":")
        speed = float(speed_text)
        job = rb._Job(member, 0, rb.DEFAULT_CUT_DURATION, ("medob",), rb.DEFAULT_DESIGN,
                      False, True, "output")  # fmt: skip
        config = load_preset(member)
        machine = catalog_machine(config)
        index = int(member.rsplit("-", 1)[1])
        sweep = simulate(config, "sweep", seed=rb._seed(0, index, 0.0, 0)).without_truth()
        ident = identify_stage(sweep, machine)
        stage = calibrate_observer(sweep, ident, rb._band(config)).stage
        ref = reference_stage(config)
        idle = [simulate(config, "idle", spindle_speed=speed, run=k, duration=job.cut_duration,
                         seed=rb._seed(0, index, speed, k)).without_truth()
                for k in range(1, rb.IDLE_RUNS + 1)]  # fmt: skip
        cut = simulate(config, "cut", spindle_speed=speed, run=rb.IDLE_RUNS + 1,
                       duration=job.cut_duration, seed=rb._seed(0, index, speed, rb.IDLE_RUNS + 1))
        cutoff = rb.comparison_cutoff(speed / 60.0 * config.cutting.flutes)
        window = tuple(cut.meta.extra["cut_window"])

        def estimate(s, idle=idle, cut=cut, machine=machine, job=job):
            return rb._estimate("medob", s, idle, cut, machine, job)

        def best(e, window=window, cutoff=cutoff):
            def err(d, e=e):
                return error_std(shifted(e, d), window, cutoff=cutoff)

            res = scipy.optimize.minimize_scalar(err, bounds=(-MAX_SHIFT, MAX_SHIFT),
                                                 method="bounded")
            return res.x, res.fun

        def true(names, stage=stage, ref=ref):
            return dataclasses.replace(stage, **{n: getattr(ref, n) for n in names})

        ident_est, ref_est = estimate(stage), estimate(ref)
        errors = [error_std(e, window, cutoff=cutoff) for e in
                  (ident_est, estimate(true(DEAD)), estimate(true(LAG + DEAD)))]  # fmt: skip
        delay, shifted_err = best(ident_est)
        _, ref_shifted = best(ref_est)
        ref_err = error_std(ref_est, window, cutoff=cutoff)
        print(f"| {member} | {speed:.0f} | " + " | ".join(f"{x:.2f}" for x in errors)
              + f" | {delay * 1e6:+.0f} | {shifted_err:.2f} | {ref_err:.2f} | {ref_shifted:.2f} |")


if __name__ == "__main__":
    main(sys.argv[1:] or list(MISSES))
