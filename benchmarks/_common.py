"""What the benchmark scripts share: timing, and synthetic observer inputs.

Run the scripts as ``python benchmarks/X.py`` (this folder is then on ``sys.path``).
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

import numpy as np

from cutforce.friction import FrictionMap, FrictionProvenance

DT = 50e-6  #: sample period of the synthetic inputs [s]
LEAD = 0.005  #: screw lead of the synthetic stage [m]


def median_time(fn: Callable[[], object], repeats: int) -> float:
    """Return the median wall time [s] of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def signals(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Back-and-forth motion at 10 mm/s over 10 mm, quantized encoders, noisy current."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    x = 0.005 * (2 / np.pi) * np.arcsin(np.sin(2 * np.pi * 0.5 * t))
    x = np.round((x + 2e-7 * np.sin(2 * np.pi * 233.0 * t)) / 20e-9) * 20e-9
    R = LEAD / (2 * np.pi)
    theta = np.round((x / R) / (2 * np.pi / 2**17)) * (2 * np.pi / 2**17)
    current = 0.05 + 0.01 * rng.standard_normal(n)
    return current, theta, x


def friction_map() -> FrictionMap:
    """A friction map covering the motion of :func:`signals`, with a lead-period ripple."""
    edges = np.arange(-0.0052, 0.0052, 100e-6)
    c = edges + 50e-6
    return FrictionMap(
        position_start=float(edges[0]), bin_width=100e-6,
        positive=40.0 + 5.0 * np.sin(2 * np.pi * c / LEAD),
        negative=-(35.0 + 4.0 * np.sin(2 * np.pi * c / LEAD)),
        min_speed=2e-3, velocity_cutoff=20.0, provenance=FrictionProvenance(method="medob"),
    )
