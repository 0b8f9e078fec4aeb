"""Base class of the streaming force observers and their result, :class:`ForceEstimate`.

All three estimators share one signal path (the fused kernel in :mod:`._kernel`)::

    F̂ = LPF{ c_I·Ī − c_α·α_m − c_ω·ω_m − c_a·a_t − c_v·v_t − F̂_fric(x_t, sign v_t) }

and differ only in the coefficients (see :mod:`.thrust`, :mod:`.dob`, :mod:`.medob`).

Timing convention
-----------------
The backward second difference at sample k is the triangle-weighted mean of the
acceleration around t_{k-1}; the current is averaged with the same kernel (exact for a
staircase command, also through H(s)), so output k describes the force around
t_k − ``delay`` with ``delay = (dead_samples + 1) · sample_period``:

* with ``lag_compensation=True``: every signal is shifted to the most delayed one
  (dead times rounded to whole samples), so ``dead_samples`` is the largest rounded dead
  time of the stage (paper: 14 samples = 0.7 ms at 50 µs, delay 0.75 ms); with
  ``fractional_delay=True`` the positions are delayed by their exact fractional amounts
  and ``dead_samples`` is one more than the largest dead time rounded up
  (:func:`~cutforce.observers.lag.alignment`);
* with ``lag_compensation=False``: the logged signals are taken as simultaneous and
  undelayed, ``delay`` is one sample.

The LPF's own group delay is *not* part of ``delay``: it belongs to :meth:`design_response`.

Start-up and validity
---------------------
After :meth:`reset` the signals are taken as constant before the first sample (shift
registers filled with it, H(s) and the LPF at steady state), so the output starts without
a jump. The first ``startup_samples = max shift + 2 + LPF settling`` outputs (settling:
the time for the LPF step error to fall below 1e-3; 38 samples for the paper's dead times
at 2 kHz, order 2) are flagged invalid. With a friction map, outputs are also invalid
while the table moves slower than the map's ``min_speed`` (friction is then not
subtracted) and for the LPF settling time after compensation switches on, off or changes
direction; positions outside the map raise ``ValueError``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, NamedTuple

import numpy as np
import scipy.signal

from cutforce.observers import _kernel as kern
from cutforce.observers.lag import NO_ALIGNMENT, Alignment, alignment, current_response_model
from cutforce.stage import StageParameters
from cutforce.trace import Trace

if TYPE_CHECKING:
    from cutforce.friction.map import FrictionMap

#: Default smoothing cutoff [Hz] of the table velocity that decides the friction direction
#: when no friction map is given (a map carries its own).
DEFAULT_VELOCITY_CUTOFF = 20.0

_NO_FRICTION_GRID = np.array([0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 0.0])
_NO_FRICTION_VALUES = np.zeros((2, 1))


@dataclass(frozen=True)
class ForceEstimate:
    """Estimated load force of one trace.

    Parameters
    ----------
    time : ndarray, shape (n,)
        When the estimated force acted [s]: input time minus ``delay``.
    force : ndarray, shape (n,)
        Estimated force [N], sign of the load force F_l (positive pushes towards −x).
    method : str
        ``"thrust"``, ``"dob"`` or ``"medob"``.
    delay : float
        Dead time of the aligned signals plus the difference alignment [s] (an integer
        number of samples; the LPF group delay is not included).
    valid : ndarray of bool, shape (n,)
        False during start-up and where friction compensation is undefined (slower than
        the map's speed range, and the LPF settling time after compensation switches on
        or changes direction).
    force_measured : ndarray or None, shape (n,)
        The trace's reference force shifted onto ``time`` (NaN where not available).
    sample_period : float
        Sample period [s].
    status : ndarray of uint8, shape (n,)
        Per-sample reason code (0 valid, 1 start-up, 2 slower than the friction map,
        3 outside the friction map).
    lpf_sos : ndarray, shape (order, 6)
        The observer's LPF, so that a reference can be filtered alike (its phase lag is
        part of the design response, not of ``delay``).
    friction_margin : ndarray or None, shape (n,)
        How far the friction compensation may be off [N] because the direction of motion
        is in doubt: where the table slows much faster than the velocity that picks the
        friction direction follows (into a stop, an overshoot and its return), the map's
        friction of the other direction may be the true one; the margin is the difference
        of the two at that position, 0 elsewhere (see
        :data:`~cutforce.observers._kernel.MARGIN_RATIO`). None: not known (no friction
        map, or an estimate file without it). The overload monitor allows for it.
    """

    time: np.ndarray
    force: np.ndarray
    method: str
    delay: float
    valid: np.ndarray
    force_measured: np.ndarray | None
    sample_period: float
    status: np.ndarray
    lpf_sos: np.ndarray
    friction_margin: np.ndarray | None = None

    def __len__(self) -> int:
        return int(self.force.shape[0])

    @property
    def delay_samples(self) -> int:
        """``delay`` in samples."""
        return round(self.delay / self.sample_period)


class ObserverOutput(NamedTuple):
    """One chunk through an observer (:meth:`ForceObserver.process_detailed`).

    Parameters
    ----------
    force : ndarray, shape (n,)
        Estimated force [N].
    status : ndarray of uint8, shape (n,)
        Per-sample reason code (0 valid, see :class:`ForceEstimate`).
    position, velocity : ndarray or None, shape (n,)
        Aligned table position [m] and smoothed table velocity [m/s] per output (None
        unless asked for).
    margin : ndarray or None, shape (n,)
        Friction-direction margin [N] (:attr:`ForceEstimate.friction_margin`); None
        without a friction map.
    """

    force: np.ndarray
    status: np.ndarray
    position: np.ndarray | None
    velocity: np.ndarray | None
    margin: np.ndarray | None = None


def shift_signal(x: np.ndarray, samples: int) -> np.ndarray:
    """Delay ``x`` by an integer number of samples, NaN where no earlier sample exists.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Signal.
    samples : int
        Delay [samples], >= 0.

    Returns
    -------
    ndarray, shape (n,)
        ``out[k] = x[k - samples]``.
    """
    if samples < 0:
        raise ValueError(f"samples must be >= 0, got {samples}")
    out = np.full(x.shape[0], np.nan)
    if samples < x.shape[0]:
        out[samples:] = x[: x.shape[0] - samples]
    return out


class ForceObserver:
    """Streaming force observer (base class; use a subclass or :func:`make_observer`).

    Parameters
    ----------
    stage : StageParameters
        What the estimator knows about the stage.
    cutoff : float
        LPF cutoff g [Hz]. The default 2 kHz leaves the response within 1 dB up to
        about 1 kHz (order 2).
    order : {1, 2}
        LPF order: ``(g/(s+g))**order`` (order 2 is the paper's Section 3 filter),
        discretized by the bilinear transform prewarped at ``cutoff``.
    lag_compensation : bool
        Filter the current command by H(s) of Eq. (8) and align the dead times (Fig. 9).
        Without it the signals are used as logged.
    friction : FrictionMap or None
        Total friction T̂_fric/R + F̂_fric by table position and direction.
    sample_period : float
        Sample period of the signals [s].
    viscous : bool
        Include the viscous terms D_r ω_m and C_t v_t (off, as in the paper's experiments).
    velocity_cutoff : float or None
        Cutoff [Hz] of the first-order low-pass on the table velocity whose sign picks the
        friction direction; None: the friction map's, else 20 Hz.
    fractional_delay : bool
        With lag compensation, delay the positions by their fractional dead times
        (third-order Lagrange interpolation) instead of rounding to whole samples.
    """

    method: ClassVar[str] = ""

    def __init__(
        self,
        stage: StageParameters,
        *,
        cutoff: float = 2000.0,
        order: int = 2,
        lag_compensation: bool = True,
        friction: FrictionMap | None = None,
        sample_period: float = 50e-6,
        viscous: bool = False,
        velocity_cutoff: float | None = None,
        fractional_delay: bool = False,
    ) -> None:
        if not sample_period > 0:
            raise ValueError(f"sample_period must be positive, got {sample_period}")
        if order not in (1, 2):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        nyquist = 0.5 / sample_period
        if not 0 < cutoff < nyquist:
            raise ValueError(
                f"cutoff must lie in (0, {nyquist:g}) Hz for sample_period {sample_period:g} s,"
                f" got {cutoff!r}"
            )
        self.stage = stage
        self.cutoff = float(cutoff)
        self.order = int(order)
        self.lag_compensation = bool(lag_compensation)
        self.friction = friction
        self.sample_period = float(sample_period)
        self.viscous = bool(viscous)
        self.fractional_delay = bool(fractional_delay)

        if self.lag_compensation:
            self._alignment = alignment(stage, sample_period, self.fractional_delay)
            model = current_response_model(
                stage.omega_cc, stage.omega_comp, sample_period, stage.comp_order,
                stage.comp_damping,
            )
        else:
            self._alignment = NO_ALIGNMENT
            model = current_response_model(math.inf, math.inf, sample_period)
        self._current_model = model
        self._hc = model.kernel_array()
        # LPF g/(s+g), order times, as SOS (one first-order section each)
        section = scipy.signal.butter(1, self.cutoff, output="sos", fs=1.0 / sample_period)
        self._sos = np.ascontiguousarray(np.repeat(section, self.order, axis=0))

        self._ring = kern.ring_length(self._alignment.max_shift)
        settle_tau = self.order / (2.0 * math.pi * self.cutoff)
        settle = math.ceil(-math.log(1e-3) * settle_tau / sample_period)
        self._settle = settle
        self._startup = self._alignment.max_shift + 2 + settle

        c_cur, c_alpha, c_omega, c_acc, c_vel = self._coefficients()
        par = np.zeros(kern.N_PAR)
        par[kern.PAR_C_CURRENT] = c_cur
        par[kern.PAR_C_ALPHA] = c_alpha
        par[kern.PAR_C_OMEGA] = c_omega if self.viscous else 0.0
        par[kern.PAR_C_ACC] = c_acc
        par[kern.PAR_C_VEL] = c_vel if self.viscous else 0.0
        par[kern.PAR_DT] = sample_period
        par[kern.PAR_SHIFT_CURRENT] = self._alignment.current_shift
        par[kern.PAR_SHIFT_MOTOR] = self._alignment.motor_shift
        par[kern.PAR_SHIFT_TABLE] = self._alignment.table_shift
        par[kern.PAR_STARTUP] = self._startup
        par[kern.PAR_SETTLE] = settle
        par[kern.PAR_RING] = self._ring
        if self._alignment.fractional:
            par[kern.PAR_FRACTIONAL] = 1.0
            par[kern.PAR_MOTOR_TAPS : kern.PAR_MOTOR_TAPS + 4] = self._alignment.motor_taps
            par[kern.PAR_TABLE_TAPS : kern.PAR_TABLE_TAPS + 4] = self._alignment.table_taps
        if friction is not None:
            self._fgrid, self._fvals = friction.kernel_arrays()
            par[kern.PAR_USE_FRICTION] = 1.0
            par[kern.PAR_MIN_SPEED] = friction.min_speed
            par[kern.PAR_COVER_SPEED] = friction.cover_speed
            if velocity_cutoff is None:
                velocity_cutoff = friction.velocity_cutoff
        else:
            self._fgrid, self._fvals = _NO_FRICTION_GRID.copy(), _NO_FRICTION_VALUES.copy()
        if velocity_cutoff is None:
            velocity_cutoff = DEFAULT_VELOCITY_CUTOFF
        if not velocity_cutoff > 0:
            raise ValueError(f"velocity_cutoff must be positive, got {velocity_cutoff!r}")
        self.velocity_cutoff = float(velocity_cutoff)
        par[kern.PAR_BETA] = 1.0 - math.exp(-2.0 * math.pi * velocity_cutoff * sample_period)
        self._par = par
        self._state = np.zeros(kern.HEADER + 3 * self._ring)
        self._margin_state = np.zeros(kern.MARGIN_STATE)
        self._report = np.empty(6)
        self._aux = kern.empty_aux()
        self.valid_: np.ndarray = np.zeros(0, dtype=bool)
        self.margin_: np.ndarray | None = None

    # -- to be provided by each method -------------------------------------------------
    def _coefficients(self) -> tuple[float, float, float, float, float]:
        """Return (c_I, c_α, c_ω, c_a, c_v) of the force balance [N per unit signal]."""
        raise NotImplementedError

    # -- configuration -----------------------------------------------------------------
    @property
    def alignment(self) -> Alignment:
        """Shift registers in samples (all zero without lag compensation)."""
        return self._alignment

    @property
    def delay_samples(self) -> int:
        """Total delay of the estimate [samples]: aligned dead time + difference alignment."""
        return self._alignment.dead_samples + 1

    @property
    def delay(self) -> float:
        """Total delay of the estimate [s] (see the module docstring)."""
        return self.delay_samples * self.sample_period

    @property
    def startup_samples(self) -> int:
        """Leading samples flagged invalid: shift registers, differences, LPF settling."""
        return self._startup

    @property
    def settle_samples(self) -> int:
        """LPF settling samples (to 1e-3) flagged invalid after friction switches.

        That is: after friction compensation switches on, off or changes direction.
        """
        return self._settle

    @property
    def lpf_group_delay(self) -> float:
        """Group delay of the LPF at low frequency [s]."""
        fs = 1.0 / self.sample_period
        f = np.array([1e-3 * self.cutoff])
        total = 0.0
        for section in self._sos:
            _, gd = scipy.signal.group_delay((section[:3], section[3:]), w=f, fs=fs)
            total += float(gd[0])
        return total * self.sample_period

    @property
    def lpf_sos(self) -> np.ndarray:
        """The implemented LPF as second-order sections, shape (order, 6)."""
        return self._sos.copy()

    @property
    def samples_processed(self) -> int:
        """Samples consumed since the last :meth:`reset`."""
        return int(self._state[0])

    def design_response(self, frequency: np.ndarray) -> np.ndarray:
        """Complex response the estimate should have relative to the true force.

        It is the implemented discrete LPF times the triangle kernel of the second
        difference, ``sinc²(f·T)`` (real, 0.8 % down at 1 kHz for T = 50 µs), both after
        removing ``delay``.

        Parameters
        ----------
        frequency : ndarray
            Frequencies [Hz].

        Returns
        -------
        ndarray of complex, same shape as ``frequency``
        """
        f = np.asarray(frequency, dtype=float)
        fs = 1.0 / self.sample_period
        _, h = scipy.signal.sosfreqz(self._sos, worN=np.atleast_1d(f).ravel(), fs=fs)
        h = h * np.sinc(np.atleast_1d(f).ravel() * self.sample_period) ** 2
        return h.reshape(f.shape)

    # -- streaming ---------------------------------------------------------------------
    def reset(self) -> None:
        """Forget all history: the next sample is treated as the first one."""
        self._state[:] = 0.0
        self._margin_state[:] = 0.0
        self.valid_ = np.zeros(0, dtype=bool)
        self.margin_ = None

    def _run(
        self,
        current: np.ndarray,
        motor_angle: np.ndarray,
        table_position: np.ndarray,
        aux: bool = False,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        cur = np.ascontiguousarray(current, dtype=np.float64)
        mot = np.ascontiguousarray(motor_angle, dtype=np.float64)
        tab = np.ascontiguousarray(table_position, dtype=np.float64)
        n = cur.shape[0]
        if cur.ndim != 1 or mot.shape != cur.shape or tab.shape != cur.shape:
            raise ValueError(
                "current, motor_angle and table_position must be 1-D of equal length, got"
                f" shapes {cur.shape}, {mot.shape}, {tab.shape}"
            )
        force = np.empty(n)
        status = np.empty(n, dtype=np.uint8)
        if aux or self.friction is not None:  # the margin needs the motion
            pos, vel = np.empty(n), np.empty(n)
        else:
            pos = vel = self._aux
        report = self._report
        report[0::3] = 0.0
        report[1::3] = np.inf
        report[2::3] = -np.inf
        saved = self._state.copy() if self.friction is not None else None
        self._kernel(cur, mot, tab, force, status, pos, vel, report)
        if saved is not None and (report[0] > 0 or report[3] > 0):
            self._state[:] = saved  # a refused chunk leaves the observer unchanged
            raise ValueError(self._coverage_message(report))
        margin = None
        if self.friction is not None:
            margin = np.empty(n)
            beta = 1.0 - math.exp(-2.0 * math.pi * kern.MARGIN_CUTOFF * self.sample_period)
            kern.margin_kernel(pos, vel, status, self._fgrid, self._fvals, self._margin_state,
                               beta, 1.0 / self.sample_period, margin)  # fmt: skip
        self.valid_ = status == kern.OK
        self.margin_ = margin
        return force, status, pos, vel, margin

    def _kernel(
        self,
        cur: np.ndarray,
        mot: np.ndarray,
        tab: np.ndarray,
        force: np.ndarray,
        status: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        report: np.ndarray,
    ) -> None:
        """Run the per-sample kernel on one chunk, carrying ``self._state`` (Eq. 7)."""
        kern.observer_kernel(
            cur, mot, tab, self._state, self._par, self._sos, self._hc,
            self._fgrid, self._fvals, force, status, pos, vel, report,
        )

    def _coverage_message(self, report: np.ndarray) -> str:
        assert self.friction is not None
        parts = []
        for row, name in ((0, "+x"), (1, "-x")):
            if report[3 * row] > 0:
                covered = self.friction.coverage(1 if row == 0 else -1)
                have = (
                    "nothing" if covered is None
                    else f"[{covered[0] * 1e3:.3f}, {covered[1] * 1e3:.3f}] mm"
                )
                parts.append(
                    f"moving towards {name} the trace needs [{report[3 * row + 1] * 1e3:.3f},"
                    f" {report[3 * row + 2] * 1e3:.3f}] mm but the friction map covers {have}"
                    f" ({int(report[3 * row])} samples outside)"
                )
        return "friction map does not cover the trace: " + "; ".join(parts)

    def process(
        self, current: np.ndarray, motor_angle: np.ndarray, table_position: np.ndarray
    ) -> np.ndarray:
        """Estimate the force for the next chunk of samples, carrying state.

        Parameters
        ----------
        current : ndarray, shape (n,)
            Motor current command [A].
        motor_angle : ndarray, shape (n,)
            Rotary-encoder angle [rad].
        table_position : ndarray, shape (n,)
            Linear-encoder position [m].

        Returns
        -------
        ndarray, shape (n,)
            Force [N]; sample k describes t_k − ``delay``. The validity of the chunk is in
            ``valid_``, its friction-direction margin in ``margin_``
            (:attr:`ForceEstimate.friction_margin`).

        Raises
        ------
        ValueError
            If the table moves where the friction map has no value; the observer state is
            then left as before the call.
        """
        return self._run(current, motor_angle, table_position)[0]

    def process_detailed(
        self,
        current: np.ndarray,
        motor_angle: np.ndarray,
        table_position: np.ndarray,
        *,
        motion: bool = False,
    ) -> ObserverOutput:
        """Like :meth:`process`, with each sample's status and, on request, its motion.

        Parameters
        ----------
        current, motor_angle, table_position : ndarray, shape (n,)
            As for :meth:`process`.
        motion : bool
            Also return the aligned table position and the smoothed table velocity the
            observer used for each output (friction identification bins exactly what the
            observer looks up).

        Returns
        -------
        ObserverOutput
        """
        force, status, pos, vel, margin = self._run(current, motor_angle, table_position,
                                                    aux=motion)  # fmt: skip
        return ObserverOutput(force, status, pos if motion else None, vel if motion else None,
                              margin)  # fmt: skip

    def estimate(self, trace: Trace) -> ForceEstimate:
        """Batch estimate of a whole trace: :meth:`reset` and one :meth:`process` call.

        Parameters
        ----------
        trace : Trace
            Logged signals; ``force_true`` is never read.

        Returns
        -------
        ForceEstimate
        """
        self._check_period(trace)
        self.reset()
        force, status, _, _, margin = self._run(trace.current, trace.motor_angle,
                                                trace.table_position)  # fmt: skip
        return self._package(trace, force, status, margin)

    def _check_period(self, trace: Trace) -> None:
        if not math.isclose(trace.sample_period, self.sample_period, rel_tol=1e-9):
            raise ValueError(
                f"trace sample_period {trace.sample_period:g} s differs from the observer's"
                f" {self.sample_period:g} s"
            )

    def _package(
        self, trace: Trace, force: np.ndarray, status: np.ndarray, margin: np.ndarray | None
    ) -> ForceEstimate:
        shift = self.delay_samples
        measured = (
            None if trace.force_measured is None else shift_signal(trace.force_measured, shift)
        )
        return ForceEstimate(
            time=trace.time - self.delay,
            force=force,
            method=self.method,
            delay=self.delay,
            valid=status == kern.OK,
            force_measured=measured,
            sample_period=self.sample_period,
            status=status,
            lpf_sos=self.lpf_sos,
            friction_margin=margin,
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(cutoff={self.cutoff:g}, order={self.order},"
            f" lag_compensation={self.lag_compensation},"
            f" friction={'yes' if self.friction is not None else 'none'},"
            f" sample_period={self.sample_period:g})"
        )
