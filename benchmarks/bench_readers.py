"""Reading a long servo log: cutforce's CSV reader against pyarrow in the same run.

Run: ``python benchmarks/bench_readers.py [--seconds 240] [--repeats 3] [--hour]``.

Generates, in a temporary folder, a 20 kHz, 5-column CSV export as a CNC writes it (time in
µs, current in mA, encoder counts, scale position in nm, a dynamometer force) of ``--seconds``
seconds (240 s: 4.8 M rows, about 210 MB), then measures, each in a fresh process (wall time,
peak resident memory), medians of ``--repeats`` runs:

* baseline: ``pyarrow.csv.read_csv`` of the whole file and ``pyarrow.parquet.write_table`` of
  two of its columns (the target of issue 10 is the estimate within 1.5x this); the modes run
  round-robin, and each ratio is the median of the rounds' ratios to that round's baseline;
* stream: :func:`cutforce.io.open_trace` through every chunk (mapped, SI, validated);
* stream + MEDOB: the same, each chunk through a streaming MEDOB observer (friction and lag
  compensation), as ``cutforce estimate`` will run (without writing its output);
* batch: :func:`cutforce.io.read_file` (the whole trace in memory).

``--hour`` adds a one-hour log (72 M rows, about 3.2 GB on disk) read by the stream and by
stream + MEDOB, once each (target: peak memory <= 1 GB). Prints numbers; no assertions. The
machine is shared: compare the ratios, not the absolute times.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RATE = 20_000  # Hz
COUNTS_PER_REV = 2**17
LEAD = 0.005


def generate(path: Path, seconds: float) -> None:
    """Write the CSV in blocks of 1 M rows (pyarrow's CSV writer)."""
    import pyarrow as pa
    import pyarrow.csv as pacsv

    n = int(seconds * RATE)
    rng = np.random.default_rng(0)
    block = 1_000_000
    position = 0.0
    with pacsv.CSVWriter(path, pa.schema([
        ("t_us", pa.int64()), ("iq_cmd_mA", pa.float64()), ("motor_enc_cnt", pa.int64()),
        ("scale_pos_nm", pa.int64()), ("fx_dyn_N", pa.float64()),
    ])) as writer:  # fmt: skip
        for start in range(0, n, block):
            k = np.arange(start, min(n, start + block))
            t = k / RATE
            # back and forth over 20 mm at up to 10 mm/s, 233 Hz tooth-pass ripple
            x = 0.01 * (2 / np.pi) * np.arcsin(np.sin(2 * np.pi * 0.25 * t)) + position
            x += 2e-7 * np.sin(2 * np.pi * 233.0 * t)
            theta = x / (LEAD / (2 * np.pi))
            current = 50.0 * np.sin(2 * np.pi * 233.0 * t) + rng.normal(0, 20.0, k.size)
            force = 10.0 * np.sin(2 * np.pi * 233.0 * t) + rng.normal(0, 1.0, k.size)
            writer.write_table(pa.table({
                "t_us": k * (1_000_000 // RATE),
                "iq_cmd_mA": np.round(current, 3),
                "motor_enc_cnt": np.rint(theta / (2 * np.pi / COUNTS_PER_REV)).astype(np.int64),
                "scale_pos_nm": np.rint(x / 1e-9).astype(np.int64),
                "fx_dyn_N": np.round(force, 4),
            }))  # fmt: skip


MACHINE = {
    "sample_period": 1.0 / RATE,
    "time": {"column": "t_us", "scale": 1e-6},
    "current": {"column": "iq_cmd_mA", "scale": 1e-3},
    "motor_angle": {"column": "motor_enc_cnt", "scale": 2 * math.pi / COUNTS_PER_REV},
    "table_position": {"column": "scale_pos_nm", "scale": 1e-9},
    "force": {"column": "fx_dyn_N"},
}


def worker(mode: str, path: str) -> None:
    """One measurement in this process; prints JSON with wall time and peak memory."""
    import resource

    from cutforce.io import SignalMapping

    mapping = SignalMapping.model_validate(MACHINE)
    if mode == "stream+medob":  # compile / load the numba kernel before timing
        from cutforce.observers import make_observer
        from cutforce.stage import StageParameters

        stage = StageParameters(
            torque_constant=0.64, screw_lead=LEAD, motor_inertia=7.1e-5, table_mass=25.0,
            omega_cc=4000.0, omega_comp=6000.0, motor_dead_time=0.7e-3,
            table_dead_time=0.3e-3,
        )  # fmt: skip
        observer = make_observer("medob", stage, sample_period=1.0 / RATE,
                                 lag_compensation=True)  # fmt: skip
        observer.process(np.zeros(2000), np.zeros(2000), np.zeros(2000))
        observer.reset()
    samples = 0
    t0 = time.perf_counter()
    if mode == "baseline":
        import pyarrow.csv as pacsv
        import pyarrow.parquet as pq

        table = pacsv.read_csv(path)
        out = Path(path).with_suffix(".parquet")
        pq.write_table(table.select(["t_us", "iq_cmd_mA"]), out)
        samples = table.num_rows
    elif mode == "batch":
        from cutforce.io import read_file

        samples = len(read_file(path, mapping).trace)
    else:
        from cutforce.io import open_trace

        for chunk in open_trace(path, mapping):
            samples += len(chunk)
            if mode == "stream+medob":
                observer.process(chunk.current, chunk.motor_angle, chunk.table_position)
    elapsed = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"seconds": elapsed, "peak_mb": peak, "samples": samples}))


def run(mode: str, path: Path) -> dict:
    out = subprocess.run([sys.executable, __file__, "--worker", mode, str(path)],
                         check=True, capture_output=True, text=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def report(path: Path, modes: list[str], repeats: int) -> None:
    """Run the modes round-robin (each round sees the same load) and print medians."""
    rounds = [{mode: run(mode, path) for mode in modes} for _ in range(repeats)]
    size = path.stat().st_size / 1e6
    rows = rounds[0][modes[-1]]["samples"]
    print(f"{path.name}: {size:.0f} MB, {rows:,} rows, median of {repeats} rounds")
    for mode in modes:
        seconds = statistics.median(r[mode]["seconds"] for r in rounds)
        peak = max(r[mode]["peak_mb"] for r in rounds)
        ratio = ""
        if "baseline" in modes:
            ratios = [r[mode]["seconds"] / r["baseline"]["seconds"] for r in rounds]
            ratio = (f"{statistics.median(ratios):5.2f}x baseline "
                     f"(rounds {min(ratios):.2f}-{max(ratios):.2f})")  # fmt: skip
        print(f"  {mode:14s} {seconds:7.2f} s  peak {peak:7.0f} MB  {ratio}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=240.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--hour", action="store_true", help="also a one-hour log (3.2 GB)")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(*args.worker)
        return
    with tempfile.TemporaryDirectory(prefix="cutforce-bench-") as tmp:
        path = Path(tmp) / "servo_20khz.csv"
        t0 = time.perf_counter()
        generate(path, args.seconds)
        print(f"generated in {time.perf_counter() - t0:.1f} s")
        report(path, ["baseline", "stream", "stream+medob", "batch"], args.repeats)
        if args.hour:
            path.unlink()
            hour = Path(tmp) / "servo_20khz_1h.csv"
            generate(hour, 3600.0)
            report(hour, ["stream", "stream+medob"], 1)


if __name__ == "__main__":
    main()
