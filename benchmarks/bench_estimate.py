"""``cutforce estimate`` on a long servo log against pyarrow in the same run: time and memory.

Run: ``python benchmarks/bench_estimate.py [--seconds 240] [--repeats 3] [--hour]``.

Prepares, in a temporary folder: a machine file (the paper2016 preset's catalog data and the
column mapping of a CNC export), a stage file identified by ``cutforce identify`` from a
simulated 4 s sweep, a MEDOB friction map built by ``cutforce friction`` from five 8 s idling
runs, and the cut: a 20 kHz, 5-column CSV export of ``--seconds`` seconds (time in µs,
current in mA, encoder counts, scale position in nm, a dynamometer force; the generator of
``bench_readers.py``: back and forth over 20 mm at 10 mm/s with a 233 Hz tooth-pass ripple;
240 s: 4.8 M rows, about 210 MB). Then measures, round-robin (``--repeats`` rounds; the machine
is shared, so each ratio is the median of the rounds' ratios to that round's baseline):

* ``baseline``: pyarrow reading the CSV (``pyarrow.csv.read_csv``) and writing two of its
  columns to Parquet (``pyarrow.parquet.write_table``) — the target is the estimate within
  1.5x of it;
* ``estimate .parquet`` / ``estimate .csv``: ``cutforce estimate`` with MEDOB, lag
  compensation and the friction map, writing Parquet or CSV.

Each is measured twice, wall time and CPU time (user + system, all threads: on a shared
machine the CPU time moves less with the load): as a subprocess (the command, start-up and
imports included; peak resident memory of the child from ``getrusage``) and in-process (the work
alone, after the imports and the numba kernel are loaded: ``run_estimate`` of the command's
job, or the two pyarrow calls); and, to tell start-up from work, both commands on a 0.5 s
file. ``--hour`` adds a one-hour log (72 M rows, about 3.2 GB on
disk): ``cutforce estimate`` to Parquet once, time and peak memory (target <= 1 GB). Prints
numbers; no assertions.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_readers import MACHINE as SIGNALS
from bench_readers import generate

IDLE_SECONDS = 8.0
IDLE_RUNS = 5
CUTFORCE = [sys.executable, "-m", "cutforce"]


def prepare(root: Path) -> dict[str, Path]:
    """Machine file, stage file (identified) and friction map (from idling runs)."""
    from cutforce.io import save_trace
    from cutforce.simulation import catalog_machine, load_preset, simulate

    cfg = load_preset("paper2016")
    drive = catalog_machine(cfg).drive
    signals = "\n".join(
        f"{key} = {value!r}" if not isinstance(value, dict)
        else f"{key} = {{ " + ", ".join(f"{k} = {v!r}" for k, v in value.items()) + " }"
        for key, value in SIGNALS.items()
    ).replace("'", '"')
    machine = root / "machine.toml"
    machine.write_text(
        "[drive]\n"
        f"torque_constant = {drive.torque_constant!r}\nscrew_lead = {drive.screw_lead!r}\n"
        f"current_loop_bandwidth = {drive.current_loop_bandwidth!r}\n"
        f"[signals]\n{signals}\n"
    )
    sweep = simulate(cfg, "sweep", seed=1, duration=4.0)
    path = save_trace(sweep, root / "sweep.parquet")
    stage = root / "stage.toml"
    # the sweep is a cutforce trace: read without the export's mapping
    bare = root / "bare.toml"
    bare.write_text(machine.read_text().split("[signals]")[0])
    _check([*CUTFORCE, "identify", path, "--machine", bare, "-o", stage])
    idle = []
    for k in range(1, IDLE_RUNS + 1):
        run = root / f"idle{k}.csv"
        generate(run, IDLE_SECONDS)
        idle.append(run)
    friction = root / "friction.parquet"
    _check([*CUTFORCE, "friction", *idle, "--machine", machine, "--stage", stage,
            "-o", friction])  # fmt: skip
    return {"machine": machine, "stage": stage, "friction": friction}


def _check(args: list[object]) -> None:
    subprocess.run([str(a) for a in args], check=True, capture_output=True)


def estimate_args(files: dict[str, Path], cut: Path, output: Path) -> list[str]:
    """The ``cutforce estimate`` command line (after ``cutforce``)."""
    return ["estimate", str(cut), "--machine", str(files["machine"]), "--stage",
            str(files["stage"]), "--friction", str(files["friction"]), "-o", str(output)]


def baseline(cut: Path, output: Path) -> int:
    """What pyarrow does in the baseline; returns the rows read."""
    import pyarrow.csv as pacsv
    import pyarrow.parquet as pq

    table = pacsv.read_csv(cut)
    pq.write_table(table.select(["t_us", "iq_cmd_mA"]), output)
    return table.num_rows


def in_process(mode: str, files: dict[str, Path], cut: Path, output: Path) -> dict:
    """Time the work alone (imports and the numba kernel loaded first)."""
    if mode == "baseline":
        import pyarrow.csv
        import pyarrow.parquet  # noqa: F401

        t0, c0 = time.perf_counter(), _cpu(resource.RUSAGE_SELF)
        rows = baseline(cut, output)
        return {"seconds": time.perf_counter() - t0, "cpu": _cpu(resource.RUSAGE_SELF) - c0,
                "rows": rows}
    from cutforce import estimation
    from cutforce.friction import load_friction
    from cutforce.identification.stage_file import load_stage
    from cutforce.machine import load_machine

    machine = load_machine(files["machine"])
    job = estimation.EstimateJob(
        cut, output, machine, load_stage(files["stage"], machine),
        estimation.EstimatorSettings.for_machine(machine, "medob"),
        load_friction(files["friction"]),
    )  # fmt: skip
    # load the observer's numba kernel on a short file before timing
    warm = estimation.EstimateJob(files["stage"].parent / "idle1.csv",
                                  output.with_name("warm" + output.suffix), *[
                                      getattr(job, f) for f in ("machine", "stage", "settings",
                                                                "friction")])  # fmt: skip
    estimation.run_estimate(warm)
    t0, c0 = time.perf_counter(), _cpu(resource.RUSAGE_SELF)
    summary = estimation.run_estimate(job)
    return {"seconds": time.perf_counter() - t0, "cpu": _cpu(resource.RUSAGE_SELF) - c0,
            "rows": summary.samples}


def _cpu(who: int) -> float:
    """User + system CPU seconds of this process (all threads) or of its children."""
    usage = resource.getrusage(who)
    return usage.ru_utime + usage.ru_stime


def subprocess_run(mode: str, files: dict[str, Path], cut: Path, output: Path) -> dict:
    """Run the command in a child of a fresh launcher: wall time and the child's peak RSS."""
    if mode == "baseline":
        command = [sys.executable, __file__, "--baseline", str(cut), str(output)]
    else:
        command = [*CUTFORCE, *estimate_args(files, cut, output)]
    launcher = (
        "import json, resource, subprocess, sys, time\n"
        "t0 = time.perf_counter()\n"
        "subprocess.run(sys.argv[1:], check=True, capture_output=True)\n"
        "wall = time.perf_counter() - t0\n"
        "usage = resource.getrusage(resource.RUSAGE_CHILDREN)\n"
        "print(json.dumps({'seconds': wall, 'peak_mb': usage.ru_maxrss / 1024,\n"
        "                  'cpu': usage.ru_utime + usage.ru_stime}))\n"
    )
    out = subprocess.run([sys.executable, "-c", launcher, *command], check=True,
                         capture_output=True, text=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def worker(mode: str, files: dict[str, Path], cut: Path, output: Path) -> None:
    """In-process measurement in a fresh process; prints JSON."""
    result = in_process(mode, files, cut, output)
    result["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(result))


def measure(mode: str, files: dict[str, Path], cut: Path, tmp: Path) -> dict:
    suffix = ".csv" if mode == "estimate .csv" else ".parquet"
    output = tmp / f"out-{mode.split()[0]}{suffix}"
    sub = subprocess_run(mode, files, cut, output)
    out = subprocess.run([sys.executable, __file__, "--worker", mode, json.dumps(
        {k: str(v) for k, v in files.items()}), str(cut), str(output)], check=True,
        capture_output=True, text=True)  # fmt: skip
    inner = json.loads(out.stdout.strip().splitlines()[-1])
    return {"sub_s": sub["seconds"], "sub_mb": sub["peak_mb"], "sub_cpu": sub["cpu"],
            "in_s": inner["seconds"], "in_mb": inner["peak_mb"], "in_cpu": inner["cpu"],
            "rows": inner["rows"]}


def startup(files: dict[str, Path], tmp: Path, repeats: int) -> None:
    """Wall time of each command on a 0.5 s file: start-up and imports, little work."""
    tiny = tmp / "tiny.csv"
    generate(tiny, 0.5)
    times: dict[str, list[float]] = {"baseline": [], "estimate .parquet": []}
    for _ in range(repeats):
        for mode in times:
            times[mode].append(subprocess_run(mode, files, tiny, tmp / "tiny.parquet")["seconds"])
    print("start-up (a 0.5 s file, 10 000 rows, as a subprocess): "
          + ", ".join(f"{m} {statistics.median(t):.2f} s" for m, t in times.items()))


def report(files: dict[str, Path], cut: Path, tmp: Path, repeats: int) -> None:
    startup(files, tmp, repeats)
    modes = ["baseline", "estimate .parquet", "estimate .csv"]
    rounds = [{m: measure(m, files, cut, tmp) for m in modes} for _ in range(repeats)]
    size = cut.stat().st_size / 1e6
    print(f"{cut.name}: {size:.0f} MB, {rounds[0]['baseline']['rows']:,} rows,"
          f" median of {repeats} rounds")
    print(f"  {'':18s} {'subprocess: wall':>16s} {'ratio':>6s} {'cpu':>7s} {'ratio':>6s}"
          f" {'peak':>8s}   {'in-process: wall':>16s} {'ratio':>6s} {'cpu':>7s} {'ratio':>6s}")
    for mode in modes:
        cells = []
        for where in ("sub", "in"):
            cell = ""
            for key in (f"{where}_s", f"{where}_cpu"):
                seconds = statistics.median(r[mode][key] for r in rounds)
                ratio = statistics.median(r[mode][key] / r["baseline"][key] for r in rounds)
                cell += f" {seconds:7.2f} s {ratio:5.2f}x"
            if where == "sub":
                cell += f" {max(r[mode]['sub_mb'] for r in rounds):5.0f} MB"
            cells.append(cell)
        print(f"  {mode:18s}  {cells[0]}    {cells[1]}")
    print("  (wall and CPU seconds, user + system, all threads; ratios: medians of each round's"
          " ratio to its baseline; peak: the child's resident set)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seconds", type=float, default=240.0)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--hour", action="store_true", help="also a one-hour log (3.2 GB)")
    parser.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    parser.add_argument("--baseline", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        mode, files, cut, output = args.worker
        worker(mode, {k: Path(v) for k, v in json.loads(files).items()}, Path(cut),
               Path(output))
        return
    if args.baseline:
        baseline(Path(args.baseline[0]), Path(args.baseline[1]))
        return
    with tempfile.TemporaryDirectory(prefix="cutforce-bench-") as name:
        tmp = Path(name)
        t0 = time.perf_counter()
        files = prepare(tmp)
        cut = tmp / "cut_20khz.csv"
        generate(cut, args.seconds)
        print(f"prepared in {time.perf_counter() - t0:.1f} s")
        report(files, cut, tmp, args.repeats)
        if args.hour:
            cut.unlink()
            hour = tmp / "cut_20khz_1h.csv"
            t0 = time.perf_counter()
            generate(hour, 3600.0)
            print(f"one-hour log generated in {time.perf_counter() - t0:.0f} s,"
                  f" {hour.stat().st_size / 1e9:.2f} GB")
            result = subprocess_run("estimate .parquet", files, hour, tmp / "hour.parquet")
            print(f"  cutforce estimate (MEDOB, friction) to .parquet: {result['seconds']:.1f} s"
                  f" wall, {result['cpu']:.1f} s CPU, peak {result['peak_mb']:.0f} MB")


if __name__ == "__main__":
    main()
