"""Time the monitors against the estimation they sit on (target: at most +20 %).

One simulated cut on the paper2016 stage (7000 min⁻¹, ``--seconds`` of full engagement) is
estimated with MEDOB and with the Kalman observer, each with friction and lag compensation as
the studies use them; the monitors (teeth, breakage, chipping, chatter, overload, path) then
run on each estimate, in one batch call and in live-sized chunks (against the observer's
streaming estimate in the same chunks). The estimate and the
monitors are timed in turn, ``--repeats`` times, all in this process, so that the baseline
shares the machine's load; the ratios are the medians of the per-turn ratios:

    python benchmarks/bench_monitoring.py [--seconds 10] [--repeats 7] [--chunk 2000]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from collections.abc import Callable

from _common import median_time

from cutforce.estimation import EstimatorSettings
from cutforce.estimation.friction import build_friction_map
from cutforce.monitoring import DEFAULT_CONFIG, ProcessInfo, ToolMonitor, monitor_input
from cutforce.monitoring.spindle import check_spindle_speed
from cutforce.observers import make_observer
from cutforce.simulation import catalog_machine, load_preset, nominal_stage, simulate

SPEED = 7000.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--chunk", type=int, default=2000, help="live chunk [samples]")
    args = parser.parse_args()

    cfg = load_preset("paper2016")
    stage = nominal_stage(cfg)
    machine = catalog_machine(cfg)
    idle = [simulate(cfg, "idle", spindle_speed=SPEED, run=k, seed=k, duration=args.seconds)
            .without_truth() for k in range(1, 6)]  # fmt: skip
    cut = simulate(cfg, "cut", spindle_speed=SPEED, run=6, seed=6, duration=args.seconds)
    trace = cut.without_truth()
    process = ProcessInfo(SPEED, cfg.cutting.flutes, force_limit=200.0)
    n = len(trace)
    print(f"cut at {SPEED:g} min^-1: {n} samples ({n * trace.sample_period:.1f} s)")
    print(f"chunks of {args.chunk} samples in the right-hand columns (estimate and monitors)")
    print(f"{'method':7s} {'estimate':>10s} {'monitors':>10s} {'ratio':>7s}"
          f" {'estimate':>10s} {'monitors':>10s} {'ratio':>7s} {'ns/sample':>10s}")  # fmt: skip
    for method in ("medob", "kalman"):
        settings = EstimatorSettings.for_machine(machine, method=method)
        fmap = build_friction_map(idle, stage, settings)
        observer = make_observer(method, stage, friction=fmap, sample_period=trace.sample_period,
                                 **settings.observer_options())  # fmt: skip
        estimate = observer.estimate(trace)
        data = monitor_input(cut, estimate)

        def batch(d=data, delay=estimate.delay) -> None:
            mon = ToolMonitor(process, trace.sample_period, config=DEFAULT_CONFIG,
                              delay=delay, keep_teeth=False)  # fmt: skip
            mon.process(d)
            mon.finish()

        def estimate_chunked(obs=observer, tr=trace) -> None:
            obs.reset()
            for a in range(0, len(tr), args.chunk):
                b = a + args.chunk
                obs.process(tr.current[a:b], tr.motor_angle[a:b], tr.table_position[a:b])

        def chunked(d=data, delay=estimate.delay) -> None:
            mon = ToolMonitor(process, trace.sample_period, delay=delay, keep_teeth=False)
            for a in range(0, len(d), args.chunk):
                mon.process(d.slice(a, a + args.chunk))
            mon.finish()

        batch()  # compile
        chunked()
        turns = [_turn((lambda obs=observer: obs.estimate(trace)), batch, estimate_chunked,
                       chunked) for _ in range(args.repeats)]  # fmt: skip
        t_est, t_mon, t_est_c, t_mon_c = (statistics.median(c) for c in zip(*turns, strict=True))
        r_mon = statistics.median(t[1] / t[0] for t in turns)
        r_chunk = statistics.median(t[3] / t[2] for t in turns)
        ns = t_mon / n * 1e9
        print(f"{method:7s} {t_est * 1e3:8.1f}ms {t_mon * 1e3:8.1f}ms {r_mon:6.1%}"
              f" {t_est_c * 1e3:8.1f}ms {t_mon_c * 1e3:8.1f}ms {r_chunk:6.1%}"
              f" {ns:10.1f}")  # fmt: skip
    t_check = median_time(
        lambda: check_spindle_speed(data.force, data.valid, trace.sample_period, process),
        args.repeats,
    )
    print(f"spindle-speed check (once per part, batch only): {t_check * 1e3:.1f} ms"
          f" ({t_check / n * 1e9:.1f} ns/sample)")
    if not math.isfinite(t_check):
        raise SystemExit(1)


def _turn(*fns: Callable[[], object]) -> tuple[float, ...]:
    """Wall time [s] of each function, called one after the other."""
    out = []
    for fn in fns:
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return tuple(out)


if __name__ == "__main__":
    main()
