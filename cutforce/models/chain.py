"""N-mass chain model of a ball-screw drive: inertias in series joined by springs.

Each element is a rotary inertia [kg·m²] with an angle coordinate [rad] or a translational
mass [kg] with a position coordinate [m]. A spring joins consecutive elements. Between two
rotary elements it is torsional [N·m/rad] and acts on the angle difference; otherwise it is
translational [N/m] and acts on ``r_i q_i - r_j q_j`` with ``r = R = lead/2π`` for a rotary end
(the screw transmission) and 1 for a translational end. Element 0 is the motor (the rotary
encoder reads it and the motor torque acts on it); ``table_index`` is the element the linear
encoder reads; ``load_index`` is where the load force F_l acts (positive towards negative x).

State ordering is ``[q_0 .. q_{N-1}, q̇_0 .. q̇_{N-1}]``; inputs ``[T_m, F_l]``; outputs
``[θ_m, x_t]``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import scipy.linalg

from cutforce.models.statespace import StateSpace

ElementKind = Literal["rotary", "translational"]
#: Where the workpiece is clamped (:meth:`MultiMassChain.with_workpiece`).
WORKPIECE_SITES = ("table", "outermost")


@dataclass(frozen=True)
class Element:
    """One inertia of the chain.

    Parameters
    ----------
    kind : {"rotary", "translational"}
        Rotary inertia [kg·m²] or translational mass [kg].
    inertia : float
        Moment of inertia [kg·m²] or mass [kg].
    damping : float
        Viscous damping to ground [N·m·s/rad] or [N·s/m].
    name : str
        Label for reports.
    """

    kind: ElementKind
    inertia: float
    damping: float = 0.0
    name: str = ""


@dataclass(frozen=True)
class Spring:
    """Spring-damper between consecutive elements.

    Parameters
    ----------
    stiffness : float
        [N·m/rad] between two rotary elements, else [N/m].
    damping : float
        Viscous damping in the same convention [N·m·s/rad] or [N·s/m].
    """

    stiffness: float
    damping: float = 0.0


@dataclass(frozen=True)
class MultiMassChain:
    """Linear chain of inertias and springs from the motor to the table and beyond.

    Parameters
    ----------
    elements : sequence of Element
        Element 0 must be the rotary motor inertia.
    springs : sequence of Spring
        ``len(elements) - 1`` springs; spring i joins elements i and i+1.
    screw_lead : float
        Ball-screw lead [m/rev]; R = lead / 2π.
    table_index : int, optional
        Element read by the linear encoder (default: the last).
    load_index : int, optional
        Element the load force acts on (default: ``table_index``).
    """

    elements: tuple[Element, ...]
    springs: tuple[Spring, ...]
    screw_lead: float
    table_index: int = -1
    load_index: int | None = None
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "elements", tuple(self.elements))
        object.__setattr__(self, "springs", tuple(self.springs))
        n = len(self.elements)
        if n < 2:
            raise ValueError("a chain needs at least two elements")
        if len(self.springs) != n - 1:
            raise ValueError(f"{n} elements need {n - 1} springs, got {len(self.springs)}")
        if self.elements[0].kind != "rotary":
            raise ValueError("element 0 must be the rotary motor inertia")
        if not self.screw_lead > 0:
            raise ValueError(f"screw_lead must be positive, got {self.screw_lead}")
        table = self.table_index % n
        load = table if self.load_index is None else self.load_index % n
        if self.elements[table].kind != "translational":
            raise ValueError("the table element must be translational")
        if self.elements[load].kind != "translational":
            raise ValueError("the load element must be translational")
        object.__setattr__(self, "table_index", table)
        object.__setattr__(self, "load_index", load)
        for e in self.elements:
            if not e.inertia > 0:
                raise ValueError(f"inertias must be positive, got {e.inertia} for {e.name!r}")

    @property
    def R(self) -> float:
        """Screw transmission R = lead / 2π [m/rad]."""
        return self.screw_lead / (2.0 * np.pi)

    @property
    def n_elements(self) -> int:
        """Number of inertias N."""
        return len(self.elements)

    def with_workpiece(self, workpiece: str) -> MultiMassChain:
        """Return the chain with the load force on the element the workpiece is clamped to.

        A motor-driven sweep cannot tell where a force beyond the table acts, nor can a cut:
        such a force reaches motor and table only through the spring that joins the outer
        structure to the table, so it moves both encoders in the same proportion wherever it
        acts (docs/calibration.md, step 4b). Where the workpiece sits is the user's
        knowledge.

        Parameters
        ----------
        workpiece : {"table", "outermost"}
            The element the linear encoder reads, or the last one of the chain (a table
            top, fixture or pallet the encoder does not read).

        Returns
        -------
        MultiMassChain
        """
        if workpiece not in WORKPIECE_SITES:
            raise ValueError(f"workpiece must be one of {WORKPIECE_SITES}, got {workpiece!r}")
        load = self.table_index if workpiece == "table" else self.n_elements - 1
        return dataclasses.replace(self, load_index=load)

    def transmission(self) -> np.ndarray:
        """Per-element factor to table-equivalent displacement: R (rotary) or 1 [m/coord]."""
        return np.array([self.R if e.kind == "rotary" else 1.0 for e in self.elements])

    def _connections(self) -> np.ndarray:
        """Rows c_i with spring i acting on ``c_i · q``; shape (N-1, N)."""
        r = self.transmission()
        conn = np.zeros((self.n_elements - 1, self.n_elements))
        for i in range(self.n_elements - 1):
            if self.elements[i].kind == "rotary" and self.elements[i + 1].kind == "rotary":
                conn[i, i], conn[i, i + 1] = 1.0, -1.0
            else:
                conn[i, i], conn[i, i + 1] = r[i], -r[i + 1]
        return conn

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mass, damping and stiffness matrices (M, C, K) in the element coordinates."""
        conn = self._connections()
        k = np.array([s.stiffness for s in self.springs])
        d = np.array([s.damping for s in self.springs])
        mass = np.diag([e.inertia for e in self.elements])
        damp = conn.T @ (d[:, None] * conn) + np.diag([e.damping for e in self.elements])
        stiff = conn.T @ (k[:, None] * conn)
        return mass, damp, stiff

    def state_space_all_inputs(self) -> StateSpace:
        """State space with one generalized-force input per element.

        Input j is a torque [N·m] (rotary) or force [N] (translational) on element j, positive
        in the direction of its coordinate. Outputs are ``[θ_m, x_t]``.
        """
        n = self.n_elements
        mass, damp, stiff = self.matrices()
        minv = np.diag(1.0 / np.diag(mass))
        a = np.zeros((2 * n, 2 * n))
        a[:n, n:] = np.eye(n)
        a[n:, :n] = -minv @ stiff
        a[n:, n:] = -minv @ damp
        b = np.zeros((2 * n, n))
        b[n:, :] = minv
        c = np.zeros((2, 2 * n))
        c[0, 0] = 1.0
        c[1, self.table_index] = 1.0
        return StateSpace(a, b, c, np.zeros((2, n)))

    def state_space(self) -> StateSpace:
        """State space with inputs ``[T_m, F_l]`` and outputs ``[θ_m, x_t]``.

        F_l enters element ``load_index`` with a minus sign (it pushes towards negative x).
        """
        full = self.state_space_all_inputs()
        b = np.column_stack([full.B[:, 0], -full.B[:, self.load_index]])
        return StateSpace(full.A, b, full.C, np.zeros((2, 2)))

    def poles(self) -> np.ndarray:
        """Eigenvalues of the state matrix [rad/s]."""
        return self.state_space().poles()

    def rigid_mass(self) -> float:
        """Total mass referred to the table, Σ m_i r_i² [kg] (rotary: J / R²)."""
        # with the springs undeformed a rotary inertia turns at θ = x / R, so it weighs J / R²
        return float(sum(e.inertia / self.R**2 if e.kind == "rotary" else e.inertia
                         for e in self.elements))

    def equivalent_stiffnesses(self) -> np.ndarray:
        """Spring stiffnesses referred to the table [N/m]: torsional ones divided by R²."""
        out = []
        for i, spring in enumerate(self.springs):
            rotary = self.elements[i].kind == "rotary" and self.elements[i + 1].kind == "rotary"
            out.append(spring.stiffness / self.R**2 if rotary else spring.stiffness)
        return np.array(out)

    def dual_inertia_split(self) -> tuple[float, float, int]:
        """Lump the chain into the two inertias of Eq. (7): cut at the softest spring.

        Between the motor (element 0) and the table element the softest spring, referred
        to the table (:meth:`equivalent_stiffnesses`), is the one the dual-inertia model
        keeps: the elements before it move with the motor encoder, those after it with the
        linear encoder, below the modes of the stiffer springs. Every element beyond the
        table is lumped with the table.

        Returns
        -------
        motor_inertia : float
            J_r = R² Σ m_i r_i² over the elements up to the cut [kg·m²].
        table_mass : float
            M_t = Σ m_i r_i² over the elements after the cut [kg].
        cut : int
            Index of the spring kept (it joins elements ``cut`` and ``cut + 1``).
        """
        r2 = self.R**2
        cut = int(np.argmin(self.equivalent_stiffnesses()[: self.table_index]))
        motor = sum(e.inertia if e.kind == "rotary" else e.inertia * r2
                    for e in self.elements[: cut + 1])
        table = sum(e.inertia / r2 if e.kind == "rotary" else e.inertia
                    for e in self.elements[cut + 1 :])
        return float(motor), float(table), cut

    def resonance_frequencies(self) -> np.ndarray:
        """Undamped natural frequencies of the flexible modes [Hz], ascending."""
        mass, _, stiff = self.matrices()
        w2 = scipy.linalg.eigh(stiff, mass, eigvals_only=True)
        w2 = np.sort(w2)[1:]  # drop the rigid-body mode (zero frequency)
        return np.sqrt(np.clip(w2, 0.0, None)) / (2.0 * np.pi)

    def antiresonance_frequencies(self) -> np.ndarray:
        """Undamped antiresonances of the motor-side response θ_m / T_m [Hz], ascending.

        They are the natural frequencies of the chain with the motor held still.
        """
        mass, _, stiff = self.matrices()
        w2 = scipy.linalg.eigh(stiff[1:, 1:], mass[1:, 1:], eigvals_only=True)
        return np.sqrt(np.clip(np.sort(w2), 0.0, None)) / (2.0 * np.pi)

    def frequency_response(self, frequency: np.ndarray) -> np.ndarray:
        """Eq. (5): ``[θ_m, x_t]`` per ``[T_m, -F_l]`` at ``frequency`` [Hz].

        Returns
        -------
        ndarray, shape (nf, 2, 2)
            ``out[:, i, j]``: output i (θ_m [rad], x_t [m]) per input j (T_m [N·m],
            -F_l [N]).
        """
        full = self.state_space_all_inputs()
        b = np.column_stack([full.B[:, 0], full.B[:, self.load_index]])
        return StateSpace(full.A, b, full.C, np.zeros((2, 2))).frequency_response(frequency)

    def acceleration_responses(self, frequency: np.ndarray) -> AccelerationResponse:
        """Accelerations per motor thrust F_m = K_t I / R = T_m / R at ``frequency`` [Hz].

        Returns
        -------
        AccelerationResponse
            ``table`` = a_t / F_m and ``motor`` = R α_m / F_m, both [1/kg].
        """
        freq = np.atleast_1d(np.asarray(frequency, dtype=float))
        h = self.frequency_response(freq)
        s2 = (2j * np.pi * freq) ** 2
        r = self.R
        return AccelerationResponse(freq, s2 * h[:, 1, 0] * r, s2 * h[:, 0, 0] * r * r)


def chain_from_frequencies(
    resonances: np.ndarray,
    antiresonances: np.ndarray,
    screw_lead: float,
    translational_mass: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Masses and stiffnesses of the motor-first chain with prescribed frequencies.

    Solves the Jacobi inverse eigenvalue problem: a chain (element 0 rotary, the rest
    translational, all springs translational-equivalent) is fixed up to scale by its free
    natural frequencies and those with the motor held still. They must interlace,
    ``a_1 < r_1 < a_2 < r_2 < ...``. The scale is set by the total translational mass.

    Parameters
    ----------
    resonances : array_like
        Undamped resonances of the free chain [Hz], ascending (N - 1 values).
    antiresonances : array_like
        Undamped antiresonances of θ_m / T_m [Hz], ascending (N - 1 values).
    screw_lead : float
        Lead [m/rev]; the motor inertia is returned in kg·m² through R = lead / 2π.
    translational_mass : float
        Sum of the translational masses [kg].

    Returns
    -------
    inertias : ndarray, shape (N,)
        Motor inertia [kg·m²] followed by the translational masses [kg].
    stiffnesses : ndarray, shape (N - 1,)
        Spring stiffnesses [N/m].
    """
    lam = np.r_[0.0, (2.0 * np.pi * np.asarray(resonances, dtype=float)) ** 2]
    mu = (2.0 * np.pi * np.asarray(antiresonances, dtype=float)) ** 2
    n = lam.size
    if mu.size != n - 1:
        raise ValueError("need as many antiresonances as resonances")
    # first components of the eigenvectors of the mass-normalised stiffness matrix
    weights = np.array(
        [np.prod(lam[i] - mu) / np.prod(np.delete(lam[i] - lam, i)) for i in range(n)]
    )
    if not np.all(weights > 0):
        raise ValueError("resonances and antiresonances must interlace: a1 < r1 < a2 < ...")
    q = np.sqrt(weights / weights.sum())
    # Lanczos tridiagonalisation of diag(lam) started from q gives the Jacobi matrix
    basis = np.zeros((n, n))
    alpha, beta = np.zeros(n), np.zeros(n - 1)
    basis[:, 0] = q
    for j in range(n):
        v = lam * basis[:, j]
        alpha[j] = basis[:, j] @ v
        v -= basis[:, : j + 1] @ (basis[:, : j + 1].T @ v)
        if j < n - 1:
            beta[j] = np.linalg.norm(v)
            basis[:, j + 1] = v / beta[j]
    jacobi = np.diag(alpha) + np.diag(beta, 1) + np.diag(beta, -1)
    _, vectors = np.linalg.eigh(jacobi)
    masses = vectors[:, 0] ** 2  # rigid-body mode of M^-1/2 K M^-1/2 is ∝ sqrt(m)
    masses *= translational_mass / masses[1:].sum()
    stiffnesses = beta * np.sqrt(masses[:-1] * masses[1:])
    r = screw_lead / (2.0 * np.pi)
    return np.r_[masses[0] * r * r, masses[1:]], stiffnesses


@dataclass(frozen=True)
class AccelerationResponse:
    """Acceleration frequency responses per motor thrust force F_m.

    Parameters
    ----------
    frequency : ndarray
        [Hz].
    table : ndarray of complex
        a_t / F_m [m/s² per N].
    motor : ndarray of complex
        R α_m / F_m [m/s² per N].
    """

    frequency: np.ndarray
    table: np.ndarray
    motor: np.ndarray
