"""Model-based force observer: a steady-state Kalman filter on an N-mass chain.

MEDOB (Eq. 7) needs no stiffness but double-differences both encoders, and its
dual-inertia model misses the higher modes. This observer runs the whole chain model
(:class:`~cutforce.models.MultiMassChain`, identified, or :func:`nominal_chain` until then)
and reads the encoders as *positions*: the current response H(s) of Eq. (8) as states
driven by the logged command; the unknown force as a random-walk state, linear between
samples (first-order hold: a continuous cutting force), optionally plus oscillators at the
tooth-pass frequency and its multiples; friction from a
:class:`~cutforce.friction.FrictionMap` as a known part of the load force (Eq. 4), so the
state estimates F_cut; θ_m and x_t as measurements with quantization noise q²/12 (catalog
resolutions), aligned like the other observers (every signal as late as the most delayed
one, :func:`~cutforce.observers.lag.alignment`). Everything is discretized exactly at the
sample period; the gain is the steady-state solution of the discrete Riccati equation.

Design
------
* **Bandwidth.** The force increment std q_F [N per sample] is bisected (log scale) until
  the filter's closed-loop response from true to estimated force, T(z) of
  :func:`error_system` (1 at DC), first falls to −3 dB at ``cutoff`` [Hz].
* **Current error** ``current_noise`` [A], process noise entering like the command: what
  the log does not tell about the torque (ripple, cogging, K_t tolerance, current-loop
  dynamics beyond H(s), unrepeated motor-side friction). With it the force comes from the
  table side of the chain (screw-nut deflection, table and structure inertia) rather than
  the motor-side balance. Default 0.03 A, about 1 % of a 400 W-class servo's rated
  current (a typical catalog torque-ripple figure); 0 trusts the command exactly.
* **Friction map** from idle runs of *this* observer
  (``build_friction_map(idle, stage, EstimatorSettings("kalman"), chain=chain)``): the filter
  does not see a motor-side friction torque as Eq. (7) does, so a MEDOB map would not
  cancel what it outputs while idling.

Timing
------
Output k estimates the force at the aligned sample instant, t_k − ``delay`` with
``delay = dead_samples · sample_period``. The filter's lag is part of
:meth:`KalmanObserver.design_response` and of its section form ``lpf_sos`` (so that
:func:`~cutforce.evaluation.error_std` filters the reference alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import scipy.linalg
import scipy.signal

from cutforce.models.chain import MultiMassChain
from cutforce.models.current import lag_state_space
from cutforce.models.statespace import StateSpace
from cutforce.observers import _kalman_kernel as kk
from cutforce.observers._kernel import MARGIN_STATE, ring_length
from cutforce.observers.base import ForceObserver
from cutforce.observers.lag import NO_ALIGNMENT, alignment
from cutforce.stage import StageParameters

if TYPE_CHECKING:
    from cutforce.friction.map import FrictionMap

#: Catalog resolutions of the paper's encoders: 17 bit per revolution [rad], 20 nm [m].
MOTOR_RESOLUTION = 2.0 * math.pi / 2**17
TABLE_RESOLUTION = 20e-9
#: Default current error [A] per sample (see the module docstring, "Design").
DEFAULT_CURRENT_NOISE = 0.03
#: Default oscillator increment std relative to the force random walk's.
HARMONIC_NOISE_RATIO = 0.1

_DESIGN_CACHE: dict[tuple, float] = {}


def nominal_chain(stage: StageParameters) -> MultiMassChain:
    """Return the dual-inertia chain of a stage's own parameters (needs ``stiffness``).

    The information-barrier-safe default plant model until an identified N-mass chain is
    passed in: ``stage.dual_inertia().to_chain()`` (motor J_r, D_r; table M_t, C_t; K_r).
    """
    return stage.dual_inertia().to_chain()


def harmonic_frequencies(
    spindle_speed: float, flutes: int, harmonics: int, runout: bool = False
) -> np.ndarray:
    """Return the oscillator frequencies [Hz]: 1…``harmonics`` times the base frequency.

    The base is the tooth pass n·z/60 for ``spindle_speed`` n [min⁻¹] and ``flutes`` z,
    or with ``runout`` the spindle rotation n/60 (runout shows all its multiples).
    """
    if not spindle_speed > 0 or flutes < 1 or harmonics < 0:
        raise ValueError(
            "need spindle_speed > 0, flutes >= 1 and harmonics >= 0, got"
            f" {spindle_speed!r}, {flutes!r}, {harmonics!r}"
        )
    base = spindle_speed / 60.0 * (1 if runout else flutes)
    return base * np.arange(1, harmonics + 1)


@dataclass(frozen=True)
class KalmanModel:
    """Discrete augmented model of the filter (aligned samples, exact discretization).

    ``x[k+1] = A x[k] + B [w[k], f[k]] + G_F (F[k+1] − F[k])``, ``y[k] = C x[k]`` with w
    the aligned current command [A], f the known friction [N] (sign of F_l) and
    y = [θ_m [rad], x_t [m]].

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, 2), (2, n)
    force_input : ndarray, shape (n,)
        G_F: the chain feels the force ramp within the step (first-order hold), the force
        state the whole increment (entry 1).
    force_row : ndarray, shape (n,)
        h with F = h·x: the random-walk state plus the oscillators' cosine states.
    force_index : int
        Index of the random-walk force state.
    harmonic_index : ndarray of int
        Indices of the oscillators' cosine states (each sine state follows).
    scale : ndarray, shape (n,)
        Typical magnitude per state (conditions the Riccati equation).
    sample_period : float
        [s].
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    force_input: np.ndarray
    force_row: np.ndarray
    force_index: int
    harmonic_index: np.ndarray
    scale: np.ndarray
    sample_period: float

    @property
    def n_states(self) -> int:
        """State dimension n."""
        return int(self.A.shape[0])


def build_model(
    chain: MultiMassChain,
    torque_constant: float,
    sample_period: float,
    *,
    omega_cc: float = math.inf,
    omega_comp: float = math.inf,
    harmonics: np.ndarray | None = None,
    position_scale: tuple[float, float] = (MOTOR_RESOLUTION, TABLE_RESOLUTION),
    comp_order: int = 1,
    comp_damping: float = 1.0,
) -> KalmanModel:
    """Augment the chain with H(s), the force state and oscillators; discretize exactly.

    Continuous model, states [chain positions, velocities | ξ | F | c_h, s_h]::

        ẋ_c = A_c x_c + b_T K_t ξ_last + b_F (F + Σ c_h + f)    (chain, Eqs. 1–4)
        ξ̇_1 = ω_cc (w − ξ_1),  ξ̇_2 = ω_comp (ξ_1 − ξ_2)          (H(s), Eq. 8)
        Ḟ = (F[k+1] − F[k]) / T,  ċ_h = −ω_h s_h,  ṡ_h = ω_h c_h

    Parameters
    ----------
    chain : MultiMassChain
        Mechanics; the load force acts on ``chain.load_index``.
    torque_constant, sample_period : float
        K_t [N·m/A], T [s].
    omega_cc, omega_comp : float
        Current-response lags [rad/s]; ``inf`` leaves a factor out (then T_m = K_t·w).
    comp_order, comp_damping
        Order (1 or 2) and ζ of the extra lag (:func:`~cutforce.models.current.lag_state_space`).
    harmonics : ndarray, optional
        Oscillator frequencies [Hz].
    position_scale : (float, float)
        Typical rotary [rad] and linear [m] position magnitudes (encoder resolutions).

    Returns
    -------
    KalmanModel
    """
    if not sample_period > 0:
        raise ValueError(f"sample_period must be positive, got {sample_period}")
    freqs = np.zeros(0) if harmonics is None else np.asarray(harmonics, dtype=float)
    nyquist = 0.5 / sample_period
    if freqs.size and not np.all((freqs > 0) & (freqs < nyquist)):
        raise ValueError(f"harmonic frequencies must lie in (0, {nyquist:g}) Hz, got {freqs}")
    if not (omega_cc > 0 and omega_comp > 0):
        raise ValueError("current-response bandwidths must be positive, got"
                         f" {omega_cc!r}, {omega_comp!r}")
    a_lag, b_lag, c_lag = lag_state_space(omega_cc, omega_comp, comp_order, comp_damping)
    mech = chain.state_space()  # inputs [T_m, F_l]; F_l enters with its minus sign
    nm, nl, nh = 2 * chain.n_elements, a_lag.shape[0], freqs.size
    i_force = nm + nl
    n = i_force + 1 + 2 * nh
    a = np.zeros((n + 1, n + 1))  # the last state is the force slope σ (first-order hold)
    b = np.zeros((n + 1, 2))
    a[:nm, :nm] = mech.A
    b_torque, b_load = mech.B[:, 0], mech.B[:, 1]
    a[nm : nm + nl, nm : nm + nl] = a_lag  # ξ̇_1 = ω_cc (w − ξ_1), ξ̇_2 = ω_comp (ξ_1 − ξ_2)
    b[nm : nm + nl, 0] = b_lag[:, 0]
    if nl:
        a[:nm, nm : nm + nl] = torque_constant * np.outer(b_torque, c_lag[0])  # T_m = K_t C ξ
    else:
        b[:nm, 0] = torque_constant * b_torque  # T_m = K_t w
    a[:nm, i_force] = b_load  # the force acts with the load force F_l
    b[:nm, 1] = b_load  # friction: a known part of F_l (Eq. 4)
    a[i_force, n] = 1.0  # Ḟ = σ within the step
    idx_h = i_force + 1 + 2 * np.arange(nh)
    for i_c, f in zip(idx_h, freqs, strict=True):
        w = 2.0 * math.pi * f
        a[:nm, i_c] = b_load
        a[i_c, i_c + 1] = -w  # ċ = −ω s
        a[i_c + 1, i_c] = w  # ṡ = ω c
    c = np.zeros((2, n + 1))
    c[:, :nm] = mech.C
    disc = StateSpace(a, b, c, np.zeros((2, 2))).discretize(sample_period)
    # σ = w_k / T over the step: x[k+1] gains Φ[:, σ] w_k / T, hence G_F
    force_input = disc.A[:n, n] / sample_period
    force_row = np.zeros(n)
    force_row[i_force] = 1.0
    force_row[idx_h] = 1.0
    pos = np.array([position_scale[0] if e.kind == "rotary" else position_scale[1]
                    for e in chain.elements])
    scale = np.concatenate([pos, pos / sample_period, np.full(nl, 1e-3), np.ones(1 + 2 * nh)])
    return KalmanModel(
        A=np.ascontiguousarray(disc.A[:n, :n]), B=np.ascontiguousarray(disc.B[:n]),
        C=np.ascontiguousarray(disc.C[:, :n]), force_input=force_input, force_row=force_row,
        force_index=i_force, harmonic_index=idx_h.astype(np.int64), scale=scale,
        sample_period=float(sample_period),
    )


@dataclass(frozen=True)
class KalmanGain:
    """Steady-state filter of a :class:`KalmanModel`.

    ``gain`` L = P Cᵀ (C P Cᵀ + R)⁻¹ (n, 2) with P the steady a-priori covariance,
    ``a_bar`` Ā = (I − L C) A, ``b_bar`` B̄ = (I − L C) B, ``covariance`` (I − L C) P.
    """

    gain: np.ndarray
    a_bar: np.ndarray
    b_bar: np.ndarray
    covariance: np.ndarray


def steady_state_gain(
    model: KalmanModel,
    force_noise: float,
    measurement_std: tuple[float, float],
    *,
    current_noise: float = 0.0,
    harmonic_noise: float = 0.0,
) -> KalmanGain:
    """Solve the discrete algebraic Riccati equation for the steady-state gain.

    Parameters
    ----------
    model : KalmanModel
    force_noise : float
        Std of the force increment per sample q_F [N], > 0.
    measurement_std : (float, float)
        Noise std of θ_m [rad] and x_t [m] (q/√12 for quantization), > 0.
    current_noise, harmonic_noise : float
        Std per sample of the current error [A] (entering like the command) and of each
        oscillator state's increment [N].

    Returns
    -------
    KalmanGain
    """
    if not force_noise > 0:
        raise ValueError(f"force_noise must be positive, got {force_noise}")
    if not (measurement_std[0] > 0 and measurement_std[1] > 0):
        raise ValueError(f"measurement noise must be positive, got {measurement_std}")
    n = model.n_states
    # Q = q_F² G_F G_Fᵀ + q_I² b_I b_Iᵀ + q_h² (oscillator states)
    q = force_noise**2 * np.outer(model.force_input, model.force_input)
    q += current_noise**2 * np.outer(model.B[:, 0], model.B[:, 0])
    for i in model.harmonic_index:
        q[i, i] += harmonic_noise**2
        q[i + 1, i + 1] += harmonic_noise**2
    # conditioning: states in units of their typical size, outputs in units of their noise
    s = model.scale.copy()
    s[model.force_index] = force_noise
    sy = np.asarray(measurement_std, dtype=float)
    a_s = model.A / s[:, None] * s[None, :]  # S⁻¹ A S
    c_s = model.C / sy[:, None] * s[None, :]  # Sy⁻¹ C S
    q_s = q / np.outer(s, s)
    try:
        p_s = scipy.linalg.solve_discrete_are(a_s.T, c_s.T, 0.5 * (q_s + q_s.T), np.eye(2))
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise ValueError(f"no steady-state Kalman gain for this model and noise: {exc}") from exc
    innov = c_s @ p_s @ c_s.T + np.eye(2)  # S = C P⁻ Cᵀ + R
    gain = np.linalg.solve(innov, c_s @ p_s).T * s[:, None] / sy[None, :]  # L = P⁻ Cᵀ S⁻¹
    ilc = np.eye(n) - gain @ model.C  # I − L C
    return KalmanGain(
        gain=np.ascontiguousarray(gain),
        a_bar=np.ascontiguousarray(ilc @ model.A),  # Ā = (I − L C) A
        b_bar=np.ascontiguousarray(ilc @ model.B),  # B̄ = (I − L C) B
        covariance=ilc @ (p_s * np.outer(s, s)),  # P⁺ = (I − L C) P⁻
    )


def error_system(model: KalmanModel, kf: KalmanGain) -> StateSpace:
    """Discrete system T(z) from the true force samples F to the estimate F̂.

    With F[k] = F[k−1] + w[k−1] (linear in between) and x̃ = x − x̂::

        x̃[k] = Ā x̃[k−1] + (I − L C) G_F w[k−1],   F̂ = F − h x̃
        ⇒ T(z) = 1 − h (zI − Ā)⁻¹ b (z − 1) = (1 − h b) − h (Ā − I)(zI − Ā)⁻¹ b

    Returns
    -------
    StateSpace
        (Ā, b, −h(Ā − I), 1 − h b) in the form D + C (zI − A)⁻¹ B.
    """
    n = model.n_states
    b = (np.eye(n) - kf.gain @ model.C) @ model.force_input
    h = model.force_row
    return StateSpace(kf.a_bar, b[:, None], (-h @ (kf.a_bar - np.eye(n)))[None, :],
                      np.array([[1.0 - h @ b]]))


def response(system: StateSpace, frequency: np.ndarray, sample_period: float) -> np.ndarray:
    """Evaluate a discrete SISO ``StateSpace`` at z = exp(j2πfT) (``frequency`` [Hz]).

    Returns an array of complex of the shape of ``frequency``.
    """
    f = np.asarray(frequency, dtype=float)
    z = np.exp(2j * math.pi * np.atleast_1d(f).ravel() * sample_period)
    eye = np.eye(system.A.shape[0])
    out = np.array([(system.C @ np.linalg.solve(zi * eye - system.A, system.B))[0, 0]
                    for zi in z]) + system.D[0, 0]
    return out.reshape(f.shape)


def to_sos(system: StateSpace) -> np.ndarray:
    """Return a stable discrete SISO ``StateSpace`` as second-order sections (n_sec, 6).

    Poles are the eigenvalues of A, zeros the finite generalized eigenvalues of the
    Rosenbrock pencil, the gain matches the DC value. scipy pads missing zeros at the
    origin (a factor z each); the relative degree m is restored by m delay sections.
    """
    # balance first (zeros and poles are invariant; the pencil is not well scaled in SI)
    a, (scale, _) = scipy.linalg.matrix_balance(system.A, permute=False, separate=True)
    b = system.B / scale[:, None]
    c = system.C * scale[None, :]
    b_norm, c_norm = np.linalg.norm(b), np.linalg.norm(c)
    b, c, d = b / b_norm, c / c_norm, system.D / (b_norm * c_norm)
    n = a.shape[0]
    poles = np.linalg.eigvals(a)
    pencil = np.zeros((n + 1, n + 1))
    pencil[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eig(np.block([[a, b], [c, d]]), pencil, right=False,
                                   homogeneous_eigvals=True)
    finite = np.abs(beta) > 1e-9 * np.maximum(np.abs(alpha), 1.0)
    zeros = alpha[finite] / beta[finite]
    zeros = zeros[np.abs(zeros) < 1e6]
    dc = float(np.real(d[0, 0] + (c @ np.linalg.solve(np.eye(n) - a, b))[0, 0]))
    k = dc * b_norm * c_norm * float(np.real(np.prod(1.0 - poles) / np.prod(1.0 - zeros)))
    sos = scipy.signal.zpk2sos(zeros, poles, k, pairing="nearest")
    delays = np.tile([0.0, 1.0, 0.0, 1.0, 0.0, 0.0], (poles.size - zeros.size, 1))
    return np.ascontiguousarray(np.vstack([sos, delays]))


def _bandwidth(system: StateSpace, grid: np.ndarray, sample_period: float) -> float:
    """First frequency on ``grid`` [Hz] where |T| falls below 1/√2 (log-interpolated)."""
    lam, vec = np.linalg.eig(system.A)  # modal form: T = D + Σ c_i b_i / (z − λ_i)
    if np.linalg.cond(vec) < 1e8:
        cb = (system.C @ vec)[0] * np.linalg.solve(vec, system.B)[:, 0]
        z = np.exp(2j * math.pi * grid * sample_period)
        mag = np.abs(system.D[0, 0] + (cb[None, :] / (z[:, None] - lam[None, :])).sum(axis=1))
    else:  # (nearly) defective: evaluate directly
        mag = np.abs(response(system, grid, sample_period))
    below = np.flatnonzero(mag < 1.0 / math.sqrt(2.0))
    if below.size == 0:
        return float(grid[-1])
    i = int(below[0])
    if i == 0:
        return float(grid[0])
    u = (math.log(1.0 / math.sqrt(2.0)) - math.log(mag[i - 1])) / math.log(mag[i] / mag[i - 1])
    return float(grid[i - 1] * (grid[i] / grid[i - 1]) ** u)


def force_noise_for_bandwidth(
    model: KalmanModel,
    bandwidth: float,
    measurement_std: tuple[float, float],
    *,
    current_noise: float = 0.0,
    harmonic_ratio: float = HARMONIC_NOISE_RATIO,
) -> float:
    """Return q_F [N per sample] for which T(z) first falls to −3 dB at ``bandwidth`` [Hz].

    Bisection on log q_F to 1e-5 relative in bandwidth; the oscillators' increment std is
    ``harmonic_ratio · q_F``. Cached on model and noise: the observers of a series of
    idling runs design once.
    """
    key = (model.A.tobytes(), model.B.tobytes(), model.force_input.tobytes(),
           model.force_row.tobytes(), bandwidth, measurement_std, current_noise, harmonic_ratio)
    if key in _DESIGN_CACHE:
        return _DESIGN_CACHE[key]
    dt = model.sample_period
    grid = np.geomspace(bandwidth / 20.0, min(4.0 * bandwidth, 0.45 / dt), 600)

    def reached(log_q: float) -> float:
        q = math.exp(log_q)
        kf = steady_state_gain(model, q, measurement_std, current_noise=current_noise,
                               harmonic_noise=harmonic_ratio * q)
        return _bandwidth(error_system(model, kf), grid, dt)

    lo, hi = math.log(1e-6), math.log(1e4)
    if reached(lo) > bandwidth or reached(hi) < bandwidth:
        raise ValueError(
            f"a design bandwidth of {bandwidth:g} Hz is out of reach for this model and noise"
        )
    while hi - lo > 1e-6:
        mid = 0.5 * (lo + hi)
        got = reached(mid)
        if abs(got / bandwidth - 1.0) < 1e-5:
            lo = hi = mid
        elif got < bandwidth:
            lo = mid
        else:
            hi = mid
    if len(_DESIGN_CACHE) > 256:
        _DESIGN_CACHE.clear()
    _DESIGN_CACHE[key] = math.exp(0.5 * (lo + hi))
    return _DESIGN_CACHE[key]


class KalmanObserver(ForceObserver):
    """Steady-state Kalman force observer on an N-mass chain (see the module docstring).

    Parameters
    ----------
    stage : StageParameters
        Catalog and identified data: K_t, lead, ωcc, ωcomp, dead times.
    chain : MultiMassChain, optional
        Plant model (an identified N-mass chain); default ``stage.chain`` when the stage
        carries an identified chain, else :func:`nominal_chain` of ``stage``. Its damping is
        used as given.
    cutoff : float
        Design bandwidth [Hz]: the −3 dB frequency of T(z), below a quarter of the
        sample rate.
    order : {1, 2} or None
        Accepted for the options shared with the LPF observers (the studies pass it); no
        effect, the response is set by ``cutoff`` and the model.
    lag_compensation : bool
        Model H(s) of Eq. (8) and align the dead times; else use the signals as logged.
    friction : FrictionMap or None
        Total friction by position and direction, identified with this observer.
    sample_period : float
        [s].
    velocity_cutoff : float or None
        Cutoff [Hz] of the velocity whose sign picks the friction direction; None: the
        friction map's, else 20 Hz.
    motor_resolution, table_resolution : float
        Encoder quantization steps [rad], [m] (catalog); measurement noise q²/12 each.
    current_noise : float
        Std of the current error per sample [A] (module docstring, "Design").
    spindle_speed, flutes, harmonics, runout
        With ``harmonics`` > 0: oscillators at :func:`harmonic_frequencies` in the force
        model (spindle speed [min⁻¹], teeth, number of multiples, spindle base frequency).
    harmonic_ratio : float
        Oscillator increment std relative to q_F (tracking width around each frequency).
    fractional_delay : bool
        With lag compensation, delay the positions by their fractional dead times
        (:func:`~cutforce.observers.lag.alignment`).
    """

    method: ClassVar[str] = "kalman"

    def __init__(
        self,
        stage: StageParameters,
        *,
        chain: MultiMassChain | None = None,
        cutoff: float = 2000.0,
        order: int | None = None,
        lag_compensation: bool = True,
        friction: FrictionMap | None = None,
        sample_period: float = 50e-6,
        velocity_cutoff: float | None = None,
        motor_resolution: float = MOTOR_RESOLUTION,
        table_resolution: float = TABLE_RESOLUTION,
        current_noise: float = DEFAULT_CURRENT_NOISE,
        spindle_speed: float | None = None,
        flutes: int | None = None,
        harmonics: int = 0,
        runout: bool = False,
        harmonic_ratio: float = HARMONIC_NOISE_RATIO,
        fractional_delay: bool = False,
    ) -> None:
        if not sample_period > 0:
            raise ValueError(f"sample_period must be positive, got {sample_period}")
        if order not in (None, 1, 2):
            raise ValueError(f"order must be 1 or 2, got {order!r}")
        if not 0 < cutoff < 0.25 / sample_period:
            raise ValueError(
                f"cutoff must lie in (0, {0.25 / sample_period:g}) Hz for sample_period"
                f" {sample_period:g} s, got {cutoff!r}"
            )
        if not (motor_resolution > 0 and table_resolution > 0):
            raise ValueError("encoder resolutions must be positive (quantization noise)")
        if not (current_noise >= 0 and harmonic_ratio > 0):
            raise ValueError("current_noise must be >= 0 and harmonic_ratio > 0, got"
                             f" {current_noise!r}, {harmonic_ratio!r}")
        if chain is None:  # the identified chain if the stage has one
            chain = stage.chain if stage.chain is not None else nominal_chain(stage)
        if not math.isclose(chain.screw_lead, stage.screw_lead, rel_tol=1e-9):
            raise ValueError(f"chain screw_lead {chain.screw_lead:g} m differs from the"
                             f" stage's {stage.screw_lead:g} m")
        freqs = np.zeros(0)
        if harmonics:
            if spindle_speed is None or flutes is None:
                raise ValueError("harmonics need spindle_speed and flutes")
            freqs = harmonic_frequencies(spindle_speed, flutes, harmonics, runout)
        self.stage = stage
        self.chain = chain
        self.cutoff = float(cutoff)
        self.order = order
        self.lag_compensation = bool(lag_compensation)
        self.friction = friction
        self.sample_period = float(sample_period)
        self.viscous = False
        self.current_noise = float(current_noise)
        self.harmonic_frequencies = freqs
        self.fractional_delay = bool(fractional_delay)

        if self.lag_compensation:
            self._alignment = alignment(stage, sample_period, self.fractional_delay)
            wcc, wcomp = stage.omega_cc, stage.omega_comp
        else:
            self._alignment = NO_ALIGNMENT
            wcc = wcomp = math.inf
        self.model = build_model(
            chain, stage.torque_constant, sample_period, omega_cc=wcc, omega_comp=wcomp,
            harmonics=freqs, position_scale=(motor_resolution, table_resolution),
            comp_order=stage.comp_order, comp_damping=stage.comp_damping,
        )
        self.measurement_std = (motor_resolution / math.sqrt(12.0),
                                table_resolution / math.sqrt(12.0))  # q / √12
        self.force_noise = force_noise_for_bandwidth(
            self.model, self.cutoff, self.measurement_std, current_noise=self.current_noise,
            harmonic_ratio=harmonic_ratio,
        )
        self.kf = steady_state_gain(
            self.model, self.force_noise, self.measurement_std,
            current_noise=self.current_noise, harmonic_noise=harmonic_ratio * self.force_noise,
        )
        self._system = error_system(self.model, self.kf)
        self._sos = to_sos(self._system)
        n = self.model.n_states
        # rest state for constant signals: x̂ = (I − Ā)⁻¹ (B̄ u + L y)
        self._rest = np.ascontiguousarray(np.linalg.solve(
            np.eye(n) - self.kf.a_bar, np.hstack([self.kf.b_bar, self.kf.gain])))
        self._ring = ring_length(self._alignment.max_shift)
        self._settle = self._settling_samples()
        self._startup = self._alignment.max_shift + 1 + self._settle

        self._par, self._fgrid, self._fvals, self.velocity_cutoff = kk.pack_parameters(
            sample_period, self._alignment, self._startup, self._settle, self._ring,
            friction, velocity_cutoff,
        )
        self._state = np.zeros(kk.state_length(n, self._ring))
        self._margin_state = np.zeros(MARGIN_STATE)
        self._report = np.empty(6)
        self._aux = kk.empty_aux()
        self.valid_: np.ndarray = np.zeros(0, dtype=bool)
        self.margin_: np.ndarray | None = None

    def _settling_samples(self) -> int:
        """Return the samples until the design step response stays within 1e-3 of 1."""
        a, b = self._system.A, self._system.B[:, 0]
        c, d = self._system.C[0], self._system.D[0, 0]
        x = np.zeros(a.shape[0])
        last_bad = 0
        for k in range(max(200, round(50.0 / (self.cutoff * self.sample_period)))):
            if abs(c @ x + d - 1.0) > 1e-3:  # y = C x + D for a unit step
                last_bad = k
            x = a @ x + b  # x = A x + B
        return last_bad + 1

    # -- configuration -----------------------------------------------------------------
    @property
    def delay_samples(self) -> int:
        """Total delay of the estimate [samples]: the aligned dead time."""
        return self._alignment.dead_samples

    @property
    def lpf_group_delay(self) -> float:
        """Group delay of T(z) at low frequency [s] (friction maps bin with it)."""
        f = 1e-3 * self.cutoff
        h = response(self._system, np.array([f]), self.sample_period)[0]
        return float(-np.angle(h) / (2.0 * math.pi * f))

    @property
    def lpf_sos(self) -> np.ndarray:
        """T(z) as second-order sections (to filter a reference alike)."""
        return self._sos.copy()

    def design_response(self, frequency: np.ndarray) -> np.ndarray:
        """Response of the estimate to a smooth true force, from the model (delay removed).

        T(z) of :func:`error_system` at z = exp(j2πfT), divided by sinc²(fT): the filter
        takes the force as linear between samples, and the samples of that interpolant
        that drive the chain as a sinusoid does are 1/sinc²(fT) larger (0.3 % at 600 Hz
        for T = 50 µs; exact to about (πfT)⁴). ``lpf_sos`` is T(z) alone.

        Parameters
        ----------
        frequency : ndarray
            Frequencies [Hz].

        Returns
        -------
        ndarray of complex, same shape as ``frequency``
        """
        f = np.asarray(frequency, dtype=float)
        return response(self._system, f, self.sample_period) / np.sinc(f * self.sample_period) ** 2

    # -- streaming ---------------------------------------------------------------------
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
        """Run the Kalman kernel on one chunk (the rest of :meth:`_run` is the base's)."""
        kk.kalman_kernel(
            cur, mot, tab, self._state, self._par, self.kf.a_bar, self.kf.b_bar,
            self.kf.gain, self.model.force_row, self._rest, self._fgrid, self._fvals,
            force, status, pos, vel, report,
        )

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}(chain={self.chain.n_elements} masses,"
            f" cutoff={self.cutoff:g}, states={self.model.n_states},"
            f" current_noise={self.current_noise:g},"
            f" lag_compensation={self.lag_compensation},"
            f" friction={'yes' if self.friction is not None else 'none'},"
            f" sample_period={self.sample_period:g})"
        )
