"""The virtual stage's servo loop as a linear system: filters, stability margins, tuning.

The simulator's controller (:mod:`.engine`) runs every control period T_c on encoder
readings that are delayed by whole plant steps h. Without friction, quantization and the
current limit the loop is linear and time-invariant at the control rate, and this module
builds it *exactly*:

* plant (chain and current response, :func:`~.simulator.plant_state_space`) discretized
  with the command held over T_c: ``x[j+1] = Φ x[j] + Γ u[j]``;
* a reading delayed by n = Q·d − m plant steps (d = T_c/h, 0 ≤ m < d) is the position at
  step (j − Q)·d + m, ``C (Φ_m x[j−Q] + Γ_m u[j−Q])`` (the modified z-transform), held in a
  shift register of Q values;
* the controller exactly as the engine computes it: backward-difference velocity, position
  P, velocity PI, DOB (it uses its own previous command), band-stop/notch sections, in the
  same order.

The loop is broken at the plant input (where an input-multiplicative uncertainty acts): the
loop gain is ``L(z) = −G(z)`` with G the transfer from the plant input to the controller's
command, and the closed loop is stable iff every pole of ``A + B C`` lies inside the unit
circle (with the position loop open one eigenvalue stays at 1: the free position).

:func:`tune_controller` chooses the gains of a stage by the paper's structure and ratios
(position P about a sixth of the velocity bandwidth, PI corner an eighth, DOB 0.75 of it)
and lowers the velocity bandwidth until both the cutting configuration (filters on,
position loop closed) and the sweep configuration (position loop open) meet the margins.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal

from cutforce.simulation.config import ControllerConfig, StageConfig, SweepConfig

__all__ = [
    "MIN_GAIN_MARGIN_DB",
    "MIN_MODULUS_MARGIN",
    "MIN_PHASE_MARGIN_DEG",
    "LoopMargins",
    "LoopModel",
    "current_filter_sos",
    "loop_margins",
    "loop_model",
    "sweep_controller",
    "tune_controller",
]

#: Margins every tuned stage meets in both configurations (the usual servo rules).
MIN_GAIN_MARGIN_DB = 6.0
MIN_PHASE_MARGIN_DEG = 30.0
MIN_MODULUS_MARGIN = 0.4

_IDENTITY_SOS = np.array([[1.0, 0.0, 0.0, 1.0, 0.0, 0.0]])
#: Sweep settings tried in turn: current filters off with full, then softer gains; then on.
_SWEEP_SETTINGS = ((False, 1.0), (False, 0.7), (False, 0.5), (False, 0.35), (False, 0.25),
                   (False, 0.18), (False, 0.12), (False, 0.08), (True, 1.0))


@functools.lru_cache(maxsize=16)
def _band_stop(order: int, low: float, high: float, fs: float) -> np.ndarray:
    """Butterworth band-stop of the current command as SOS (cached; read-only)."""
    sos = scipy.signal.butter(order, [low, high], "bandstop", output="sos", fs=fs)
    sos.setflags(write=False)
    return sos


def _notch(frequency: float, quality: float, depth: float, fs: float) -> np.ndarray:
    """Notch ``(s² + 2ζ_z ω s + ω²)/(s² + 2ζ_p ω s + ω²)`` as one SOS, ζ_p = 1/(2Q).

    ζ_z = depth·ζ_p sets the gain at the centre; bilinear transform prewarped at the centre,
    so the discrete notch has its centre, width and depth where the continuous one has.
    """
    w = 2.0 * fs * math.tan(math.pi * frequency / fs)  # prewarped [rad/s]
    zeta_p = 0.5 / quality
    b = [1.0, 2.0 * depth * zeta_p * w, w * w]
    a = [1.0, 2.0 * zeta_p * w, w * w]
    bz, az = scipy.signal.bilinear(b, a, fs=fs)
    return scipy.signal.tf2sos(bz, az)


def current_filter_sos(
    controller: ControllerConfig, control_period: float, active: bool = True
) -> np.ndarray:
    """Return the filters on the current command as second-order sections (control rate).

    Parameters
    ----------
    controller : ControllerConfig
        Band-stop edges (``bsf_low`` > 0 switches it on) and notch (``notch_frequency`` > 0).
    control_period : float
        [s].
    active : bool
        False: no filter (the sweep, unless ``[sweep] bsf``).

    Returns
    -------
    ndarray, shape (n_sections, 6)
        The band-stop's sections followed by the notch's; one identity section if none.
    """
    fs = 1.0 / control_period
    parts = []
    if active and controller.bsf_low > 0:
        parts.append(_band_stop(controller.bsf_order, controller.bsf_low, controller.bsf_high, fs))
    if active and controller.notch_frequency > 0:
        parts.append(_notch(controller.notch_frequency, controller.notch_quality,
                            controller.notch_depth, fs))
    if not parts:
        return _IDENTITY_SOS.copy()
    return parts[0] if len(parts) == 1 else np.vstack(parts)


def sweep_controller(config: StageConfig) -> ControllerConfig:
    """Return the sweep's controller: velocity PI gains and DOB bandwidth × ``gain_scale``.

    Commissioning practice: the FRF is measured with softer velocity-loop gains when the
    loop would ring at the resonance with the current filters off. A scale of 1 returns
    the controller itself.
    """
    k = config.sweep.gain_scale
    ctrl = config.controller
    if k == 1.0:
        return ctrl
    return ctrl.model_copy(update={
        "velocity_gain": k * ctrl.velocity_gain,
        "velocity_integral_gain": k * ctrl.velocity_integral_gain,
        "dob_bandwidth": k * ctrl.dob_bandwidth,
    })


@dataclass(frozen=True)
class LoopModel:
    """The servo loop at the control rate, broken at the plant input.

    ``z[j+1] = A z[j] + B w[j] + B_ref v[j]``, ``u[j] = C z[j] + D_ref v[j]``: w is the
    plant's input current, v the velocity command at the table [m/s], u the controller's
    current command; closing the loop is ``w = u``.

    Parameters
    ----------
    A, B, C : ndarray, shapes (n, n), (n, 1), (1, n)
    B_ref, D_ref : ndarray, shapes (n, 1), (1, 1)
    control_period : float
        [s].
    position_loop : bool
        Whether the position loop is closed (else one closed-loop eigenvalue is 1).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    B_ref: np.ndarray
    D_ref: np.ndarray
    control_period: float
    position_loop: bool

    def loop_gain(self, frequency: np.ndarray) -> np.ndarray:
        """``L(e^{jωT_c}) = −C (zI − A)⁻¹ B`` at ``frequency`` [Hz] (complex, same shape)."""
        return -_response(self.A, self.B, self.C, 0.0, frequency, self.control_period)

    def closed_loop_response(self, frequency: np.ndarray) -> np.ndarray:
        """Velocity command [m/s] → current command [A] of the closed loop at ``frequency``.

        ``C (zI − A − B C)⁻¹ (B D_ref + B_ref) + D_ref`` by direct solves: a transfer-function
        form (``scipy.signal.dlti`` of this state space) is numerically unusable at this order
        (tens of states, poles at and near z = 1) and returned gains off by up to 10⁵.
        """
        a, b, c, d = self.closed_loop()
        return _response(a, b, c, float(d[0, 0]), frequency, self.control_period)

    def closed_loop_poles(self) -> np.ndarray:
        """Eigenvalues of ``A + B C`` (the z-plane poles of the closed loop)."""
        return np.linalg.eigvals(self.A + self.B @ self.C)

    def closed_loop(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Return ``(A + B C, B D_ref + B_ref, C, D_ref)``: velocity → current command."""
        return (self.A + self.B @ self.C, self.B @ self.D_ref + self.B_ref, self.C, self.D_ref)


def _response(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: float, frequency: np.ndarray,
              period: float) -> np.ndarray:  # fmt: skip
    """``C (zI − A)⁻¹ B + D`` at ``frequency`` [Hz], z = e^{jωT} (complex, same shape)."""
    f = np.atleast_1d(np.asarray(frequency, dtype=float))
    z = np.exp(2j * math.pi * f * period)
    eye = np.eye(a.shape[0])
    g = np.empty(z.size, dtype=complex)
    for start in range(0, z.size, 512):  # batched solves (the rigid body is defective)
        zz = z[start : start + 512]
        x = np.linalg.solve(zz[:, None, None] * eye - a, b[None, :, :])
        g[start : start + 512] = (c[None, :, :] @ x)[:, 0, 0] + d
    return g.reshape(np.shape(frequency))


@dataclass(frozen=True)
class LoopMargins:
    """Stability and margins of one loop configuration.

    Parameters
    ----------
    stable : bool
        All closed-loop poles inside the unit circle (the free position of an open position
        loop excepted).
    spectral_radius : float
        Largest closed-loop pole magnitude (without that free position).
    gain_margin_db : float
        Smallest 1/|L| at a −180° crossing with |L| < 1 [dB] (inf: none): how much the loop
        gain may grow. Crossings with |L| > 1 (at low frequency, where the integrators turn
        the phase) bound a gain *reduction* and are covered by the modulus margin.
    phase_margin_deg : float
        Smallest 180° + arg L at a |L| = 1 crossing [deg] (inf: none).
    modulus_margin : float
        min |1 + L| over frequency (the distance of the Nyquist curve from −1).
    crossover_frequency : float
        Lowest |L| = 1 crossing [Hz] (the velocity-loop bandwidth).
    """

    stable: bool
    spectral_radius: float
    gain_margin_db: float
    phase_margin_deg: float
    modulus_margin: float
    crossover_frequency: float

    def meets(
        self,
        gain_margin_db: float = MIN_GAIN_MARGIN_DB,
        phase_margin_deg: float = MIN_PHASE_MARGIN_DEG,
        modulus_margin: float = MIN_MODULUS_MARGIN,
    ) -> bool:
        """Whether the loop is stable with at least these margins."""
        return (
            self.stable
            and self.gain_margin_db >= gain_margin_db
            and self.phase_margin_deg >= phase_margin_deg
            and self.modulus_margin >= modulus_margin
        )


def _held(a: np.ndarray, b: np.ndarray, time: float) -> tuple[np.ndarray, np.ndarray]:
    """(Φ, Γ) of ``ẋ = A x + B u`` over ``time`` with u held (exact, matrix exponential)."""
    n = a.shape[0]
    aug = np.zeros((n + 1, n + 1))
    aug[:n, :n] = a * time
    aug[:n, n] = b * time
    e = scipy.linalg.expm(aug)
    return e[:n, :n], e[:n, n]


def loop_model(config: StageConfig, *, sweep: bool = False) -> LoopModel:
    """Build the linear loop of a stage (see the module docstring).

    Parameters
    ----------
    config : StageConfig
        The virtual machine.
    sweep : bool
        The sweep's configuration: position loop open, filters as ``[sweep] bsf`` says.

    Returns
    -------
    LoopModel
    """
    from cutforce.simulation.plant import plant_state_space  # the simulator's own plant

    ctrl, timing = (sweep_controller(config) if sweep else config.controller), config.timing
    h, tc = timing.plant_step, timing.control_period
    d = round(tc / h)
    plant = plant_state_space(config)
    a_c, b_c = plant.A, plant.B[:, 0]
    c_theta = plant.C[0]
    c_table = plant.C[1]
    phi, gamma = _held(a_c, b_c, tc)
    position_loop = not sweep
    sos = current_filter_sos(ctrl, tc, active=not (sweep and not config.sweep.bsf))
    kp = ctrl.position_gain if position_loop else 0.0
    r = config.plant.screw_lead / (2.0 * math.pi)
    kt = config.drive.torque_constant
    dob_a = math.exp(-ctrl.dob_bandwidth * tc)
    jg = ctrl.dob_inertia * ctrl.dob_bandwidth

    registers = []  # (Q, row, input weight) per reading: p[j] = row·x[j] + weight·u[j]
    for dead_time, row in ((config.encoders.motor_dead_time, c_theta),
                           (config.encoders.table_dead_time, c_table)):
        n = round(dead_time / h)
        q = -(-n // d)  # ceil
        m = q * d - n
        if q == 0:
            registers.append((0, row, 0.0))
        else:
            phi_m, gamma_m = _held(a_c, b_c, m * h) if m else (np.eye(a_c.shape[0]), 0 * b_c)
            registers.append((q, row @ phi_m, float(row @ gamma_m)))
    n_x = a_c.shape[0]
    q_m, q_t = registers[0][0], registers[1][0]
    n_sos = sos.shape[0]
    # z = [x, motor register (q_m), table register (q_t), θ_prev, integ, dob, sos 2·n, u_prev]
    i_rm = n_x
    i_rt = i_rm + q_m
    i_th = i_rt + q_t
    i_int, i_dob, i_sos = i_th + 1, i_th + 2, i_th + 3
    i_up = i_sos + 2 * n_sos
    n_z = i_up + 1

    def step(z: np.ndarray, w: float, v_ref: float) -> tuple[np.ndarray, float]:
        """One control tick of the engine's controller and the plant (linear part)."""
        x = z[:n_x]
        theta = z[i_rm + q_m - 1] if q_m else c_theta @ x
        xt = z[i_rt + q_t - 1] if q_t else c_table @ x
        omega = (theta - z[i_th]) / tc
        err = (v_ref + kp * (-xt)) / r - omega
        integ = z[i_int] + ctrl.velocity_integral_gain * err * tc
        i_ref = ctrl.velocity_gain * err + integ
        dob = z[i_dob]
        if ctrl.dob_bandwidth > 0.0:
            dob = dob_a * dob + (1.0 - dob_a) * (kt * z[i_up] + jg * omega)
            i_ref += (dob - jg * omega) / kt
        y = i_ref
        zs = z[i_sos:i_up].reshape(n_sos, 2).copy()
        for k in range(n_sos):  # direct form II transposed, as the engine
            xin = y
            y = sos[k, 0] * xin + zs[k, 0]
            zs[k, 0] = sos[k, 1] * xin - sos[k, 4] * y + zs[k, 1]
            zs[k, 1] = sos[k, 2] * xin - sos[k, 5] * y
        out = np.empty(n_z)
        out[:n_x] = phi @ x + gamma * w
        for base, (q, row, weight) in ((i_rm, registers[0]), (i_rt, registers[1])):
            if q:
                out[base + 1 : base + q] = z[base : base + q - 1]
                out[base] = row @ x + weight * w
        out[i_th] = theta
        out[i_int] = integ
        out[i_dob] = dob
        out[i_sos:i_up] = zs.ravel()
        out[i_up] = y
        return out, y

    eye = np.eye(n_z)
    a = np.empty((n_z, n_z))
    c = np.empty((1, n_z))
    for k in range(n_z):  # the tick is linear: its matrix column by column
        a[:, k], c[0, k] = step(eye[k], 0.0, 0.0)
    b = step(np.zeros(n_z), 1.0, 0.0)[0][:, None]
    b_ref, d_ref = step(np.zeros(n_z), 0.0, 1.0)
    return LoopModel(a, b, c, b_ref[:, None], np.array([[d_ref]]), tc, position_loop)


def _crossings(f: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Return the indices i where x changes sign between f[i] and f[i+1]."""
    return np.flatnonzero(np.sign(x[:-1]) * np.sign(x[1:]) < 0)


def loop_margins(config: StageConfig, *, sweep: bool = False, n_points: int = 4000) -> LoopMargins:
    """Closed-loop stability and the margins of the loop broken at the plant input.

    Parameters
    ----------
    config : StageConfig
        The virtual machine.
    sweep : bool
        The sweep's configuration (position loop open).
    n_points : int
        Frequencies (log-spaced from 0.1 Hz to just below the control Nyquist frequency).

    Returns
    -------
    LoopMargins
    """
    model = loop_model(config, sweep=sweep)
    poles = model.closed_loop_poles()
    mag = np.abs(poles)
    if not model.position_loop:  # the free position: one eigenvalue at 1
        mag = np.delete(mag, int(np.argmin(np.abs(poles - 1.0))))
    radius = float(mag.max())
    nyquist = 0.5 / model.control_period
    f = np.geomspace(0.1, 0.999 * nyquist, n_points)
    loop = model.loop_gain(f)
    modulus = float(np.min(np.abs(1.0 + loop)))
    gm = math.inf
    for i in _crossings(f, loop.imag):  # arg L = ±180° where Im L changes sign with Re L < 0
        u = loop.imag[i] / (loop.imag[i] - loop.imag[i + 1])
        re = loop.real[i] + u * (loop.real[i + 1] - loop.real[i])
        if -1.0 < re < 0:  # a crossing inside the unit circle: the gain may grow by 1/|L|
            gm = min(gm, -20.0 * math.log10(-re))
    pm, crossover = math.inf, math.nan
    level = np.log(np.abs(loop))
    for i in _crossings(f, level):
        u = level[i] / (level[i] - level[i + 1])
        phase = np.angle(loop[i]) + u * np.angle(loop[i + 1] / loop[i])
        pm = min(pm, math.degrees(math.pi - abs(phase)))  # 180° + arg L, arg wrapped
        if math.isnan(crossover):
            crossover = float(f[i] * (f[i + 1] / f[i]) ** u)
    return LoopMargins(radius < 1.0, radius, gm, pm, modulus, crossover)


def tune_controller(
    config: StageConfig,
    *,
    dob_inertia: float,
    max_bandwidth: float = 80.0,
    min_bandwidth: float = 5.0,
) -> tuple[ControllerConfig, SweepConfig, LoopMargins, LoopMargins]:
    """Gains of the stage's P–PI–DOB controller that meet the margins in both configurations.

    Parameters
    ----------
    config : StageConfig
        The stage; its controller's filters are kept, its gains replaced.
    dob_inertia : float
        The controller's rigid-body inertia at the motor [kg·m²] (from the data sheet:
        nominal J_r + M_t R²); also the inertia of the velocity-gain design.
    max_bandwidth, min_bandwidth : float
        Range of the velocity-loop design bandwidth f_v [Hz], tried from the top down in
        steps of 10 %.

    Returns
    -------
    (ControllerConfig, SweepConfig, LoopMargins, LoopMargins)
        The gains; the sweep's settings (current filters off, the velocity loop softened
        as far as needed — to 8 % — so that it does not ring at the resonance, else
        filters on); the margins of the cutting and of the sweep configuration.

    Raises
    ------
    ValueError
        If no bandwidth in the range meets the margins.
    """
    f_v = max_bandwidth
    while f_v >= min_bandwidth:
        w_v = 2.0 * math.pi * f_v
        gains = config.controller.model_copy(update={
            "velocity_gain": dob_inertia * w_v / config.drive.torque_constant,
            "velocity_integral_gain": dob_inertia * w_v * w_v / 8.0 / config.drive.torque_constant,
            "position_gain": w_v / 6.0,
            "dob_bandwidth": 0.75 * w_v,
            "dob_inertia": dob_inertia,
        })
        trial = config.model_copy(update={"controller": gains})
        cut = loop_margins(trial)
        if cut.meets():
            for filters, scale in _SWEEP_SETTINGS:
                sweep_cfg = trial.model_copy(update={"sweep": trial.sweep.model_copy(
                    update={"bsf": filters, "gain_scale": scale})})
                sweep = loop_margins(sweep_cfg, sweep=True)
                if sweep.meets():
                    return gains, sweep_cfg.sweep, cut, sweep
        f_v *= 0.9
    raise ValueError(
        f"stage {config.name}: no velocity bandwidth in [{min_bandwidth:g}, {max_bandwidth:g}] Hz"
        " meets the margins"
    )
