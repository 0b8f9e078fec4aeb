"""Comparison filter, error statistics, spectra and the synthetic bench's helpers."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pytest
import scipy.signal
from synthetic_bench import triangle_average

from cutforce.evaluation import (
    comparison_filter,
    error_std,
    plot_spectrum,
    spectrum,
    tooth_pass_harmonics,
)
from cutforce.observers import ForceEstimate

DT = 50e-6


def sine(frequency, n=20000, amplitude=1.0):
    return amplitude * np.sin(2 * np.pi * frequency * np.arange(n) * DT)


def make_estimate(force, reference, valid=None):
    n = force.shape[0]
    return ForceEstimate(
        time=np.arange(n) * DT, force=force, method="medob", delay=DT,
        valid=np.ones(n, bool) if valid is None else valid, force_measured=reference,
        sample_period=DT, status=np.zeros(n, np.uint8),
        lpf_sos=scipy.signal.butter(1, 2000.0, output="sos", fs=1 / DT),
    )


def test_comparison_filter_is_the_zero_phase_8th_order_butterworth():
    x = np.random.default_rng(0).normal(size=5000)
    sos = scipy.signal.butter(8, 400.0, output="sos", fs=1 / DT)
    np.testing.assert_allclose(comparison_filter(x, DT), scipy.signal.sosfiltfilt(sos, x),
                               rtol=1e-12, atol=1e-12)


def test_comparison_filter_passes_100_hz_and_kills_1_khz():
    mid = slice(5000, 15000)
    passed = comparison_filter(sine(100.0), DT)
    np.testing.assert_allclose(passed[mid], sine(100.0)[mid], atol=2e-3)  # zero phase
    assert np.max(np.abs(comparison_filter(sine(1000.0), DT)[mid])) < 1e-4
    with pytest.raises(ValueError, match="NaN"):
        comparison_filter(np.array([0.0, np.nan, 1.0]), DT)
    with pytest.raises(ValueError, match="cutoff must lie in"):
        comparison_filter(sine(10.0), DT, cutoff=20000.0)


def test_error_std_of_a_known_difference():
    ref = sine(30.0, amplitude=20.0)
    est = make_estimate(ref + sine(50.0, amplitude=2.0) + sine(2000.0, amplitude=5.0), ref)
    window = (0.2, 0.8)
    got = error_std(est, window, match_lpf=False)
    assert got == pytest.approx(2.0 / np.sqrt(2), rel=1e-3)  # 2 kHz removed by the filter
    unfiltered = error_std(est, window, filtered=False, match_lpf=False)
    assert unfiltered == pytest.approx(np.sqrt((4 + 25) / 2), rel=1e-3)
    # matching the LPF: an estimate that is exactly LPF{reference} has no error
    exact = scipy.signal.sosfilt(est.lpf_sos, ref,
                                 zi=scipy.signal.sosfilt_zi(est.lpf_sos) * ref[0])[0]
    assert error_std(make_estimate(exact, ref), window) < 1e-9
    assert error_std(make_estimate(exact, ref), window, match_lpf=False) > 0.01


def test_error_std_refuses_bad_windows():
    ref = sine(30.0)
    valid = np.ones(ref.size, bool)
    valid[9000:9010] = False
    est = make_estimate(ref.copy(), ref, valid)
    assert error_std(est, (0.1, 0.4), match_lpf=False) < 1e-9  # inside one valid stretch
    with pytest.raises(ValueError, match="contains 10 invalid"):
        error_std(est, (0.1, 0.6))
    with pytest.raises(ValueError, match="holds no sample"):
        error_std(est, (5.0, 6.0))
    with pytest.raises(ValueError, match="no force_measured"):
        error_std(make_estimate(ref, None), (0.1, 0.4))


def test_spectrum_finds_a_tooth_pass_peak():
    x = sine(235.0, n=40000, amplitude=3.0) + sine(470.0, n=40000, amplitude=1.0)
    spec = spectrum(x, DT, resolution=5.0)
    assert spec.frequency[1] - spec.frequency[0] == pytest.approx(5.0)
    k = int(np.argmax(spec.amplitude))
    assert spec.frequency[k] == pytest.approx(235.0)
    assert spec.amplitude[k] == pytest.approx(3.0, rel=1e-3)
    assert spec.amplitude[np.argmin(np.abs(spec.frequency - 470.0))] == pytest.approx(1.0,
                                                                                      rel=1e-3)
    # the density integrates to the variance
    df = spec.frequency[1] - spec.frequency[0]
    assert np.sum(spec.psd) * df == pytest.approx(np.var(x), rel=0.02)


def test_tooth_pass_harmonics():
    np.testing.assert_allclose(tooth_pass_harmonics(7000, 2, 1000.0),
                               [233.333333, 466.666667, 700.0, 933.333333], rtol=1e-6)
    np.testing.assert_allclose(tooth_pass_harmonics(12000, 2, 800.0), [400.0, 800.0])
    with pytest.raises(ValueError, match="flutes"):
        tooth_pass_harmonics(1000, 0, 100.0)


def test_plot_spectrum_marks_the_harmonics():
    fig, ax = plt.subplots()
    spec = spectrum(sine(233.0, n=8000), DT)
    out = plot_spectrum(ax, spec, spindle_speed=7000, flutes=2, f_max=1000.0, mark_spindle=True)
    assert out is ax
    marks = [line for line in ax.get_lines() if line.get_xdata()[0] == line.get_xdata()[-1]]
    assert sorted(round(float(m.get_xdata()[0]), 1) for m in marks) == [116.7, 233.3, 466.7,
                                                                        700.0, 933.3]
    plt.close(fig)


def test_triangle_average_weights():
    m = 4
    fine = np.repeat(np.arange(6.0), m)  # staircase k over [t_k, t_{k+1})
    tri = triangle_average(fine, m)
    # around t_k the window holds values k-1 and k with equal weight
    np.testing.assert_allclose(tri[1:-1], np.arange(1, 5) - 0.5)
    assert np.isnan(tri[0])
    assert np.isnan(tri[-1])
