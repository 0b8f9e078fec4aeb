"""How fast the command line answers: ``cutforce --help`` and ``cutforce estimate --help``.

Target (issue 9): each within 0.3 s of ``python -c "import click"`` on the same machine,
medians of interleaved runs (the machine is shared: the difference to the baseline measured
in the same run is the figure, not the absolute time).

    python benchmarks/bench_startup.py [--repeats 15]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time

TARGET = 0.3  # s above the baseline


def wall_time(argv: list[str]) -> float:
    """Wall time [s] of one run of ``argv`` (output discarded; it must succeed)."""
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    script = shutil.which("cutforce")
    cases = {
        'python -c "import click" (baseline)': [sys.executable, "-c", "import click"],
        "python -m cutforce --help": [sys.executable, "-m", "cutforce", "--help"],
        "python -m cutforce estimate --help": [sys.executable, "-m", "cutforce", "estimate",
                                               "--help"],
    }
    if script is not None:
        cases["cutforce --help"] = [script, "--help"]
        cases["cutforce estimate --help"] = [script, "estimate", "--help"]
    for argv in cases.values():  # warm the file cache and the byte-code
        wall_time(argv)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):  # interleaved, so that load changes hit every case alike
        for name, argv in cases.items():
            times[name].append(wall_time(argv))
    medians = {name: statistics.median(t) for name, t in times.items()}
    base = medians['python -c "import click" (baseline)']
    print(f"median of {args.repeats} interleaved runs; target: within {TARGET:.1f} s of the"
          " baseline")
    for name, median in medians.items():
        extra = "" if median == base else (
            f"  +{median - base:.3f} s ({'met' if median - base <= TARGET else 'NOT met'})")
        print(f"  {name:38s} {median:.3f} s{extra}")


if __name__ == "__main__":
    main()
