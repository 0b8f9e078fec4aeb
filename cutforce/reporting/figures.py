"""Report figures (matplotlib, Agg canvas, no screen), each returned as PNG bytes.

Every function draws on a bare :class:`~matplotlib.figure.Figure` attached to a
``FigureCanvasAgg``: no pyplot, hence no global backend or figure state, safe in threads
and on machines without a display.

* :func:`fit_png`: measured vs fitted FRFs with the usable band (paper Figs. 10–11);
* :func:`friction_png`, :func:`friction_feeds_png`: per-run friction curves with their
  mean and the discarded runs (Figs. 6–7), and the maps of several feeds (Fig. 8);
* :func:`time_png`, :func:`spectrum_png`: estimate vs dynamometer after the comparison
  filter, and their spectra with the tooth-pass harmonics (Figs. 12–18);
* :func:`sweep_png`: error std over spindle speed per estimator, without and with phase-lag
  compensation (Fig. 19).
"""

from __future__ import annotations

import io
import math
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from cutforce.estimation import CutComparison, SpindleSweepResult
from cutforce.evaluation import compared_signals, plot_spectrum, spectrum
from cutforce.friction.map import FrictionMap
from cutforce.identification.plot import plot_fit
from cutforce.identification.result import FitResult

__all__ = [
    "DPI",
    "METHOD_COLORS",
    "METHOD_NAMES",
    "fit_png",
    "friction_feeds_png",
    "friction_png",
    "method_color",
    "method_name",
    "spectrum_png",
    "sweep_png",
    "time_png",
    "time_span",
]

DPI = 100
METHOD_COLORS: dict[str, str] = {
    "thrust": "tab:orange",
    "dob": "tab:green",
    "medob": "tab:blue",
    "kalman": "tab:purple",
}
METHOD_NAMES: dict[str, str] = {
    "thrust": "motor thrust",
    "dob": "DOB",
    "medob": "MEDOB",
    "kalman": "Kalman",
}
_SPEED_UNIT = "min$^{-1}$"
#: Paper Section 5.3: MEDOB error std below 5 N up to 10 000 min⁻¹.
PAPER_TARGET = 5.0
_SPECTRUM_TOP = 1000.0  # Hz, as the paper's FFT plots


def method_color(method: str) -> str:
    """Colour of an estimator, the same in every figure."""
    return METHOD_COLORS.get(method, "tab:gray")


def method_name(method: str) -> str:
    """Display name of an estimator."""
    return METHOD_NAMES.get(method, method)


def _figure(width: float, height: float) -> Figure:
    fig = Figure(figsize=(width, height))
    FigureCanvasAgg(fig)
    return fig


def _png(fig: Figure, dpi: int = DPI) -> bytes:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


# ---------------------------------------------------------------------------------------------
# Identification


def fit_png(result: FitResult, dpi: int = DPI) -> bytes:
    """Bode plot of an identification (:func:`~cutforce.identification.plot.plot_fit`).

    Parameters
    ----------
    result : FitResult
        The identification.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        PNG image.
    """
    with tempfile.TemporaryDirectory(prefix="cutforce-fit-") as tmp:
        return plot_fit(result, Path(tmp) / "fit.png", dpi=dpi).read_bytes()


# ---------------------------------------------------------------------------------------------
# Friction


def _directions(friction: FrictionMap) -> list[tuple[int, str, str]]:
    """Directions worth drawing: (row, name, line style).

    A direction with under a quarter of the other's bins is a stub at the stroke end (the
    speed only crosses the keep threshold there); it would squash the axis and is left out.
    """
    counts = [int(np.isfinite(friction.positive).sum()), int(np.isfinite(friction.negative).sum())]
    out = []
    for row, name, style in ((0, "towards +x", "-"), (1, "towards −x", "--")):
        if counts[row] > 0 and counts[row] >= 0.25 * max(counts):
            out.append((row, name, style))
    return out


def _left_out(friction: FrictionMap) -> str:
    drawn = {row for row, _, _ in _directions(friction)}
    names = []
    for row, name in ((0, "+x"), (1, "−x")):
        n = int(np.isfinite(friction.positive if row == 0 else friction.negative).sum())
        if n and row not in drawn:
            names.append(f"{name}: {n} bins not drawn")
    return f" ({'; '.join(names)})" if names else ""


def _friction_panel(ax: Axes, friction: FrictionMap, title: str, legend: bool) -> None:
    x = friction.bin_centres * 1e3
    discarded = set(friction.discarded)
    kept_colors = iter(["tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple",
                        "tab:brown", "tab:pink", "tab:olive", "tab:cyan"] * 4)
    colors = {run: ("0.65" if run in discarded else next(kept_colors)) for run in friction.runs}
    for k, (row, name, style) in enumerate(_directions(friction)):
        mean = friction.positive if row == 0 else friction.negative
        for run, curves in zip(friction.runs, friction.run_curves, strict=False):
            gone = run in discarded
            label = f"run {run}" + (" (discarded)" if gone else "")
            ax.plot(x, curves[row], color=colors[run], lw=0.8, ls=":" if gone else style,
                    label=label if k == 0 else None)
        ax.plot(x, mean, color="k", lw=1.8, ls=style, label=f"map (mean of kept runs), {name}")
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("table position [mm]")
    ax.set_ylabel("friction T̂/R + F̂ [N]")
    ax.grid(True, alpha=0.3)
    if legend:
        ax.legend(fontsize=7, loc="best")


def friction_png(maps: Mapping[str, FrictionMap], max_panels: int = 6, dpi: int = DPI) -> bytes:
    """Per-run friction curves, the map (mean of the kept runs) and the discarded runs.

    One panel per map (paper Figs. 6–7), at most ``max_panels`` (the first ones).

    Parameters
    ----------
    maps : mapping of str to FrictionMap
        Label → map.
    max_panels : int
        Largest number of panels.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        PNG image.
    """
    if not maps:
        raise ValueError("no friction map to draw")
    items = list(maps.items())[:max_panels]
    ncols = min(3, len(items))
    nrows = math.ceil(len(items) / ncols)
    fig = _figure(4.2 * ncols, 3.4 * nrows + 0.4)
    axes = np.atleast_1d(fig.subplots(nrows, ncols, squeeze=False)).ravel()
    for k, (label, fm) in enumerate(items):
        dev = ", ".join(f"{v:.2f}" for v in fm.per_run_deviation)
        title = f"{label}{_left_out(fm)}\nper-run deviation [N]: {dev}"
        _friction_panel(axes[k], fm, title, legend=k == 0)
    for ax in axes[len(items):]:
        ax.set_visible(False)
    fig.suptitle("friction from idling runs: thin lines per run (dotted grey: discarded"
                 " warm-up runs), black: the map", fontsize=10)
    fig.tight_layout()
    return _png(fig, dpi)


def friction_feeds_png(maps: Mapping[str, FrictionMap], dpi: int = DPI) -> bytes:
    """Draw the maps of several feed speeds on one axis (paper Fig. 8).

    Parameters
    ----------
    maps : mapping of str to FrictionMap
        Label → map.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        PNG image.
    """
    if not maps:
        raise ValueError("no friction map to draw")
    fig = _figure(8.0, 4.0)
    ax = fig.subplots()
    palette = [f"C{i}" for i in range(10)]
    for k, (label, fm) in enumerate(maps.items()):
        feed = fm.feed_speed
        text = label if feed is None else f"{label} ({feed * 1e3:.3g} mm/s)"
        for row, _, style in _directions(fm):
            curve = fm.positive if row == 0 else fm.negative
            ax.plot(fm.bin_centres * 1e3, curve, color=palette[k % 10], ls=style, lw=1.2,
                    label=text if row == _directions(fm)[0][0] else None)
    ax.set_xlabel("table position [mm]")
    ax.set_ylabel("friction T̂/R + F̂ [N]")
    ax.set_title("friction maps for the feed rates (mean of the kept idling runs)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    return _png(fig, dpi)


# ---------------------------------------------------------------------------------------------
# Cutting tests


def time_span(case: CutComparison) -> tuple[float, float]:
    """Stretch of the scoring window drawn in the time plots [s].

    About ten tooth-pass periods (30 ms to 0.25 s), centred in the window; 0.1 s when the
    tooth pass is unknown.
    """
    w0, w1 = case.window
    f_tp = case.tooth_pass_frequency
    length = 0.1 if f_tp is None else min(max(10.0 / f_tp, 0.03), 0.25)
    length = min(length, w1 - w0)
    start = w0 + 0.5 * (w1 - w0 - length)
    return start, start + length


def _lag_text(flag: bool) -> str:
    return "with lag compensation" if flag else "without lag compensation"


def _score_text(case: CutComparison, method: str) -> str:
    parts = []
    for lag in case.lag_settings:
        err = case.run(method, lag).error_std
        if err is not None:
            parts.append(f"{err:.2f} N {'lag comp.' if lag else 'raw'}")
    return ("error std " + ", ".join(parts)) if parts else "no reference force"


def time_png(case: CutComparison, dpi: int = DPI) -> bytes:
    """Estimate vs dynamometer after the comparison filter, one row per estimator.

    Parameters
    ----------
    case : CutComparison
        The estimates of one cut.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        PNG image.
    """
    span = time_span(case)
    methods = case.methods
    fig = _figure(10.0, 1.9 * len(methods) + 1.0)
    axes = np.atleast_1d(fig.subplots(len(methods), 1, sharex=True, sharey=True, squeeze=False))
    axes = axes.ravel()
    main_lag = case.lag_settings[-1]
    for ax, method in zip(axes, methods, strict=True):
        reference_drawn = False
        for lag in case.lag_settings:
            run = case.run(method, lag)
            t, est, ref = compared_signals(run.estimate, span)
            if ref is not None and not reference_drawn:
                ax.plot(t, ref, color="k", lw=1.2, label="dynamometer")
                reference_drawn = True
            primary = lag == main_lag
            ax.plot(t, est, color=method_color(method) if primary else "0.55",
                    lw=1.2 if primary else 0.8, ls="-" if primary else "--",
                    label=f"{method_name(method)}, {_lag_text(lag)}")
        ax.set_title(f"{method_name(method)}: {_score_text(case, method)}", fontsize=9,
                     loc="left")
        ax.set_ylabel("force [N]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=3)
    low, high = axes[0].get_ylim()
    axes[0].set_ylim(low, high + 0.4 * (high - low))  # room for the legends above the data
    axes[-1].set_xlabel("time [s] (when the force acted)")
    fig.suptitle(f"{case.label}: {_speed_text(case)}, 400 Hz 8th-order zero-phase low-pass on"
                 " estimate and dynamometer", fontsize=10)
    fig.tight_layout()
    return _png(fig, dpi)


def _speed_text(case: CutComparison) -> str:
    if case.spindle_speed is None:
        return "spindle speed unknown"
    text = f"{case.spindle_speed:g} {_SPEED_UNIT}"
    f_tp = case.tooth_pass_frequency
    return text if f_tp is None else f"{text}, tooth pass {f_tp:.4g} Hz"


def spectrum_png(case: CutComparison, dpi: int = DPI) -> bytes:
    """Amplitude spectra of estimate and dynamometer with the tooth-pass harmonics.

    One row per estimator, all on the same axis range (as the paper's Figs. 13, 15, 17);
    the estimate with the last lag setting of the case (normally: compensated). Spectra are
    of the unfiltered signals over the scoring window (dynamometer through the observer's
    LPF, as scored); the 400 Hz comparison cutoff is marked.

    Parameters
    ----------
    case : CutComparison
        The estimates of one cut.
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        PNG image.
    """
    methods = case.methods
    lag = case.lag_settings[-1]
    fig = _figure(10.0, 1.9 * len(methods) + 1.0)
    axes = np.atleast_1d(fig.subplots(len(methods), 1, sharex=True, sharey=True, squeeze=False))
    axes = axes.ravel()
    w0, w1 = case.window
    top_amp = 0.0
    for ax, method in zip(axes, methods, strict=True):
        est = case.run(method, lag).estimate
        period = est.sample_period
        f_max = min(_SPECTRUM_TOP, 0.45 / period)
        resolution = max(2.0, 2.0 / (w1 - w0))
        _, force, ref = compared_signals(est, case.window, filtered=False)
        if ref is not None:
            spec_ref = spectrum(ref, period, resolution)
            plot_spectrum(ax, spec_ref, f_max=f_max, color="k", lw=1.0, label="dynamometer")
            top_amp = max(top_amp, float(spec_ref.amplitude[spec_ref.frequency > 1.0].max()))
        spec = spectrum(force, period, resolution)
        top_amp = max(top_amp, float(spec.amplitude[spec.frequency > 1.0].max()))
        plot_spectrum(ax, spec, spindle_speed=case.spindle_speed, flutes=case.flutes or 2,
                      f_max=f_max, mark_spindle=case.spindle_speed is not None,
                      color=method_color(method), lw=1.0, label=method_name(method))
        ax.axvline(400.0, color="0.2", lw=2.0, alpha=0.25, label="400 Hz comparison cutoff")
        ax.set_title(f"{method_name(method)} ({_lag_text(lag)}): {_score_text(case, method)}",
                     fontsize=9, loc="left")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper right", ncol=2)
        if ax is not axes[-1]:
            ax.set_xlabel("")
    if top_amp > 0:
        axes[0].set_ylim(0.0, 1.35 * top_amp)  # room for the legends above the peaks
    harmonics = "" if case.flutes is None else f" ({case.flutes} flutes)"
    fig.suptitle(f"{case.label}: spectra over the scoring window, {_speed_text(case)}"
                 f"{harmonics}; dashed: tooth-pass harmonics, dotted: spindle rotation",
                 fontsize=10)
    fig.tight_layout()
    return _png(fig, dpi)


def sweep_png(result: SpindleSweepResult, dpi: int = DPI) -> bytes:
    """Error std over spindle speed per estimator, without and with lag compensation.

    Parameters
    ----------
    result : SpindleSweepResult
        The study (paper Fig. 19 (a) and (b)).
    dpi : int
        Resolution.

    Returns
    -------
    bytes
        PNG image.
    """
    lags = tuple(dict.fromkeys(r.lag_compensation for r in result.records))
    fig = _figure(5.0 * len(lags), 4.4)
    axes = np.atleast_1d(fig.subplots(1, len(lags), sharey=True, squeeze=False)).ravel()
    speeds = np.array(result.spindle_speeds)
    top = PAPER_TARGET
    for ax, lag in zip(axes, lags, strict=True):
        for method in result.methods:
            err = np.array([result.error(s, method, lag) for s in speeds])
            top = max(top, float(np.nanmax(err)))
            ax.plot(speeds, err, marker="o", color=method_color(method), label=method_name(method))
        ref = np.array([result.record(s, result.methods[0], lag).reference_std for s in speeds])
        ax.plot(speeds, ref, color="0.6", ls="--", lw=0.9, label="dynamometer std (signal size)")
        ax.axhline(PAPER_TARGET, color="tab:red", ls=":", lw=0.9,
                   label="5 N (paper: MEDOB below up to 10 000 min$^{-1}$)")
        ax.set_title(f"({'b' if lag else 'a'}) {_lag_text(lag)}", fontsize=10)
        ax.set_xlabel(f"spindle speed [{_SPEED_UNIT}]")
        ax.grid(True, alpha=0.3)
    axes[0].set_ylabel("std of estimation error [N]")
    axes[0].set_ylim(0.0, 1.08 * top)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=min(len(labels), 6), fontsize=8)
    fig.suptitle(f"estimation error over spindle speed, preset {result.preset} (cf. paper"
                 " Fig. 19)", fontsize=10)
    fig.tight_layout(rect=(0.0, 0.1, 1.0, 1.0))  # the legend below the panels
    return _png(fig, dpi)

