"""A seeded family of plausible full-closed ball-screw stages nobody here designed.

Member ``k`` of family ``s`` is the preset ``family-<s>-<k>``: :func:`family_member` draws it
from ``SeedSequence([s, k])``, tunes its controller and writes it as preset TOML
(:func:`family_toml`); :func:`~cutforce.simulation.loader.load_preset` accepts the name, and
:func:`write_family` writes the files, so a failing case reruns by name or by file.

What a member draws (catalog ranges of ball-screw axes; every value in the TOML):

* **mechanics** — lead 5–20 mm (catalog leads), table + workpiece 10–500 kg (log-uniform),
  a screw sized to the load (16–50 mm, 0.4–1.2 m), a servomotor sized by the load inertia
  ratio (0.7–6), 2–5 masses from the templates below; stiffnesses from steel screws, nut,
  bearing, bracket and coupling catalog ranges, then scaled together (within a factor 4) so
  the first resonance lands at a log-uniform target in 80–600 Hz; 1–5 % damping per spring.
  Templates: ``motor+screw | table``; ``motor | screw | table`` (coupling–screw torsion);
  ``motor+screw | table | top`` (table top or fixture with the workpiece);
  ``motor | screw | nut | table`` (nut/bearing housing axial mode), ``motor | screw |
  table | top``, ``motor+screw | nut | table | top``; ``motor | screw | nut | table | top``.
* **drive** — K_t 0.35–1.6 N·m/A, a current limit for 10–40 m/s² of the rigid mass; a
  designed current loop ω_cc of 2500–6000 rad/s (catalog) whose true bandwidth is 0.85–1.35
  times that, times an extra lag of first or second order (ζ 0.5–1) at 1500–20 000 rad/s;
  torque ripple 0.02–0.06 % of the current limit.
* **encoders** — 17 to 23 bit rotary, 1–50 nm linear; dead times of the two positions
  0.1–1.2 ms on the 25 µs plant step, at least 0.1 ms apart, either one larger.
* **controller** — 100, 200 or 250 µs; a band-stop (order 1–2, ±30 % around the first
  resonance) or a notch (Q 1.5–4, −14 to −30 dB) at the first resonance; gains by
  :func:`~cutforce.simulation.servo.tune_controller` with the data sheet's rigid inertia,
  checked for margins with the position loop closed and in the sweep's configuration (the
  filters stay on during the sweep where the velocity loop would otherwise ring).
* **friction** — guides (μ 0.002–0.006 of the weight plus 5–30 N of seals, viscous), nut and
  bearings (10–60 N at the table, scaled with the screw) with a lead-period ripple of
  10–30 % and its second harmonic, warm-up, run scatter, fast noise and slow drift of 1–2 %
  and 4–8 % of the Coulomb level.
* **cutting** — aluminium end milling (2–4 flutes, 6–12 mm, slot/up/down, 0.1–0.5 mm deep,
  20–50 µm per tooth); the spindle speeds put the tooth pass at 0.35, 0.8, 1.0 and 1.4
  times the first resonance (below, near, at, above), with enough flutes to stay at or
  below 24 000 min⁻¹.
* **sweep** — 10–1000 Hz in 12 s with the velocity amplitude that drives half the current
  limit above the velocity loop (at most the limit anywhere in the band, at most 5 mm of
  travel at 10 Hz); the
  current filters off and the velocity loop softened where it would ring without them
  (:func:`~cutforce.simulation.servo.tune_controller`).
* **nominal** (the data sheet) — catalog K_t, lead, encoder resolutions and ω_cc; rotor +
  coupling + computed screw inertia and table + workpiece mass from drawings, a few per cent
  off; no stiffness, no extra lag, no dead times (nobody measured them yet).
"""

from __future__ import annotations

import functools
import itertools
import math
import os
import re
import tomllib
from pathlib import Path

import numpy as np

from cutforce.io.atomic import atomic_write_text
from cutforce.simulation.config import StageConfig
from cutforce.simulation.preset_toml import preset_toml

__all__ = [
    "FAMILY_PATTERN",
    "TOOTH_PASS_RATIOS",
    "family_member",
    "family_name",
    "family_toml",
    "write_family",
]

#: Preset names of family members: ``family-<seed>-<index>``.
FAMILY_PATTERN = re.compile(r"family-(\d+)-(\d+)")
#: Tooth-pass frequency of the four spindle speeds per first resonance (below … above).
TOOTH_PASS_RATIOS = (0.35, 0.8, 1.0, 1.4)
LEADS = (5e-3, 8e-3, 10e-3, 12e-3, 16e-3, 20e-3)
SCREW_DIAMETERS = (16e-3, 20e-3, 25e-3, 32e-3, 40e-3, 50e-3)
MOTOR_COUNTS = (2**17, 2**20, 2**22, 2**23)
LINEAR_RESOLUTIONS = (1e-9, 5e-9, 10e-9, 20e-9, 50e-9)
#: Control periods: whole multiples of the 50 µs logging period (the logged command then
#: changes only at sample instants, as the identification's hold model assumes).
CONTROL_PERIODS = (100e-6, 200e-6, 250e-6)
MAX_SPINDLE_SPEED = 24000.0
PLANT_STEP = 25e-6
SAMPLE_PERIOD = 50e-6
_STEEL_DENSITY, _STEEL_E, _STEEL_G = 7850.0, 210e9, 80e9
_TEMPLATES = {
    2: (("motor+screw", "table"),),
    3: (("motor", "screw", "table"), ("motor+screw", "table", "top")),
    4: (("motor", "screw", "nut", "table"), ("motor", "screw", "table", "top"),
        ("motor+screw", "nut", "table", "top")),
    5: (("motor", "screw", "nut", "table", "top"),),
}
_NAMES = {
    "motor": "motor rotor and coupling",
    "motor+screw": "motor, coupling and screw",
    "screw": "ball screw",
    "nut": "nut and bearing housing",
    "table": "table",
    "top": "table top, fixture and workpiece",
}


def family_name(seed: int, index: int) -> str:
    """Preset name of member ``index`` of family ``seed``."""
    return f"family-{int(seed)}-{int(index)}"


def _loguniform(rng: np.random.Generator, low: float, high: float) -> float:
    return float(math.exp(rng.uniform(math.log(low), math.log(high))))


def _series(*k: float) -> float:
    return 1.0 / sum(1.0 / v for v in k)


def _mechanics(rng: np.random.Generator) -> dict:
    """Chain of one member: elements, springs (before scaling), table and load index."""
    lead = float(rng.choice(LEADS))
    r = lead / (2.0 * math.pi)
    load = _loguniform(rng, 10.0, 500.0)  # table + workpiece [kg]
    d_target = 16e-3 * (load / 10.0) ** 0.3
    diameter = float(min(SCREW_DIAMETERS, key=lambda d: abs(math.log(d / d_target))))
    length = rng.uniform(0.4, 1.2)
    d_eff = 0.85 * diameter  # root diameter
    j_screw = math.pi * _STEEL_DENSITY * length * d_eff**4 / 32.0
    j_coupling = _loguniform(rng, 0.05, 0.3) * j_screw
    j_rotor = (load * r * r + j_screw) / _loguniform(rng, 0.7, 6.0)
    n = int(rng.integers(2, 6))
    template = _TEMPLATES[n][int(rng.integers(len(_TEMPLATES[n])))]
    top_share = _loguniform(rng, 0.08, 0.35) if "top" in template else 0.0
    nut_mass = _loguniform(rng, 0.02, 0.08) * load if "nut" in template else 0.0
    # springs from the catalog ranges (all in their own units)
    loaded = rng.uniform(0.25, 0.9) * length  # screw length between bearing and nut
    k_screw_axial = _STEEL_E * math.pi * d_eff**2 / 4.0 / loaded
    k_nut = _loguniform(rng, 2e8, 1.5e9) * diameter / 25e-3
    k_bearing = _loguniform(rng, 3e8, 2e9) * diameter / 25e-3
    k_bracket = _loguniform(rng, 3e8, 3e9)
    k_coupling = _loguniform(rng, 2e3, 5e4) * math.sqrt(j_rotor / 1e-4)  # [N·m/rad]
    k_torsion = _series(k_coupling, _STEEL_G * math.pi * d_eff**4 / 32.0 / loaded)
    f_top = _loguniform(rng, 350.0, 2500.0)

    inertia = {
        "motor": j_rotor + 0.5 * j_coupling,
        "motor+screw": j_rotor + j_coupling + j_screw,
        "screw": j_screw + 0.5 * j_coupling,
        "nut": nut_mass,
        "table": load * (1.0 - top_share),
        "top": load * top_share,
    }
    springs = []
    for a, b in itertools.pairwise(template):
        if b == "screw":
            springs.append(k_torsion)
        elif b == "nut":
            springs.append(_series(k_screw_axial, k_bearing))
        elif b == "table" and a == "nut":
            springs.append(_series(k_nut, k_bracket))
        elif b == "table":
            springs.append(_series(k_screw_axial, k_bearing, k_nut))
        else:  # the top structure on the table
            springs.append(inertia["top"] * (2.0 * math.pi * f_top) ** 2)
    kinds = ["rotary" if e in ("motor", "motor+screw", "screw") else "translational"
             for e in template]
    return {
        "lead": lead, "load": load, "template": template, "kinds": kinds,
        "inertias": [inertia[e] for e in template], "springs": springs,
        "table_index": template.index("table"),
        "load_index": template.index("top") if "top" in template and rng.random() < 0.5
        else template.index("table"),
        "rotor": j_rotor, "coupling": j_coupling, "screw": j_screw, "diameter": diameter,
    }


def _plant(mech: dict, scale: float, zetas: np.ndarray) -> dict:
    """Plant table for the chain with all springs scaled by ``scale`` and damped by ``zetas``."""
    from cutforce.models.chain import Element, MultiMassChain, Spring

    r = mech["lead"] / (2.0 * math.pi)
    chain = MultiMassChain(
        tuple(Element(k, m) for k, m in zip(mech["kinds"], mech["inertias"], strict=True)),
        tuple(Spring(scale * k) for k in mech["springs"]), mech["lead"],
        table_index=mech["table_index"], load_index=mech["load_index"],
    )
    mass = np.array([m / r**2 if k == "rotary" else m
                     for k, m in zip(mech["kinds"], mech["inertias"], strict=True)])
    k_eq = chain.equivalent_stiffnesses()
    mu = mass[:-1] * mass[1:] / (mass[:-1] + mass[1:])
    # c = 2ζ sqrt(k μ) in the spring's own units: k_eq·(own/eq) with the same factor on c
    own = np.array([s.stiffness for s in chain.springs]) / k_eq
    damping = 2.0 * zetas * np.sqrt(k_eq * mu) * own
    return {
        "screw_lead": mech["lead"],
        "table_index": mech["table_index"],
        "load_index": mech["load_index"],
        "elements": [{"kind": k, "inertia": float(m), "damping": 0.0, "name": _NAMES[e]}
                     for k, m, e in zip(mech["kinds"], mech["inertias"], mech["template"],
                                        strict=True)],
        "springs": [{"stiffness": float(scale * k), "damping": float(c)}
                    for k, c in zip(mech["springs"], damping, strict=True)],
    }


def _first_resonance(mech: dict) -> float:
    from cutforce.simulation.config import PlantConfig

    plant = PlantConfig.model_validate(_plant(mech, 1.0, np.zeros(len(mech["springs"]))))
    return float(plant.chain().resonance_frequencies()[0])


def _dead_times(rng: np.random.Generator) -> tuple[float, float]:
    grid = np.arange(round(0.1e-3 / PLANT_STEP), round(1.2e-3 / PLANT_STEP) + 1) * PLANT_STEP
    while True:
        t_a, t_b = (float(round(v, 9)) for v in rng.choice(grid, 2))
        if abs(t_a - t_b) >= 0.1e-3 - 1e-12:
            return t_a, t_b


def _draw(seed: int, index: int) -> tuple[dict, dict]:
    """Draw a member: the preset dictionary (controller gains still zero) and its facts."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))
    for _ in range(100):
        mech = _mechanics(rng)
        target = _loguniform(rng, 80.0, 600.0)
        scale = (target / _first_resonance(mech)) ** 2
        if 0.25 <= scale <= 4.0:
            break
    else:  # pragma: no cover - the ranges overlap widely
        raise RuntimeError(f"family member {seed}-{index}: no plausible stiffness scale")
    zetas = np.array([_loguniform(rng, 0.01, 0.05) for _ in mech["springs"]])
    plant = _plant(mech, scale, zetas)
    lead, load = mech["lead"], mech["load"]
    r = lead / (2.0 * math.pi)
    rigid = sum(m / r**2 if k == "rotary" else m
                for k, m in zip(mech["kinds"], mech["inertias"], strict=True))

    kt = _loguniform(rng, 0.35, 1.6)
    current_limit = _loguniform(rng, 10.0, 40.0) * rigid * r / kt
    omega_design = _loguniform(rng, 2500.0, 6000.0)
    extra_order = 1 if rng.random() < 0.5 else 2
    drive = {
        "torque_constant": kt,
        "current_limit": current_limit,
        "omega_cc": omega_design * rng.uniform(0.85, 1.35),
        "omega_extra": _loguniform(rng, 1500.0, 20000.0),
        "current_noise_std": rng.uniform(2e-4, 6e-4) * current_limit,
        "extra_order": extra_order,
        "extra_damping": rng.uniform(0.5, 1.0) if extra_order == 2 else 1.0,
    }
    t_a, t_b = _dead_times(rng)
    counts = int(rng.choice(MOTOR_COUNTS))
    resolution = float(rng.choice(LINEAR_RESOLUTIONS))
    encoders = {"motor_counts_per_rev": counts, "linear_resolution": resolution,
                "motor_dead_time": t_a, "table_dead_time": t_b}
    control = float(rng.choice(CONTROL_PERIODS))
    timing = {"plant_step": PLANT_STEP, "control_period": control, "sample_period": SAMPLE_PERIOD}
    controller = {"position_gain": 0.0, "velocity_gain": 1.0}
    if rng.random() < 0.5:
        controller.update(bsf_low=target / 1.3, bsf_high=target * 1.3,
                          bsf_order=int(rng.integers(1, 3)))
    else:
        controller.update(notch_frequency=target, notch_quality=rng.uniform(1.5, 4.0),
                          notch_depth=_loguniform(rng, 0.03, 0.2))

    weight = 9.81 * load
    nut_friction = _loguniform(rng, 10.0, 60.0) * mech["diameter"] / 20e-3  # [N] at the table
    guide_friction = rng.uniform(0.002, 0.006) * weight + rng.uniform(5.0, 30.0)
    coulomb = nut_friction + guide_friction
    ripple = rng.uniform(0.1, 0.3) * nut_friction
    friction = {
        "table_coulomb": guide_friction,
        "table_viscous": _loguniform(rng, 50.0, 600.0),
        "motor_coulomb": nut_friction * r,
        "motor_viscous": _loguniform(rng, 1e-5, 1e-4) * math.sqrt(mech["rotor"] / 5e-5),
        "smoothing_velocity": 1e-4,
        "ripple_amplitudes": [ripple, ripple * rng.uniform(0.2, 0.5)],
        "ripple_phases": [float(v) for v in rng.uniform(0.0, 2.0 * math.pi, 2)],
        "trend_slope": rng.uniform(-200.0, 200.0),
        "warmup_drop": rng.uniform(0.05, 0.15),
        "warmup_runs": rng.uniform(0.5, 1.0),
        "run_scatter": rng.uniform(0.005, 0.015),
        "noise_std": rng.uniform(0.01, 0.02) * coulomb,
        "noise_bandwidth": rng.uniform(20.0, 40.0),
        "drift_std": rng.uniform(0.04, 0.08) * coulomb,
        "drift_bandwidth": 0.02,
    }

    min_flutes = math.ceil(max(TOOTH_PASS_RATIOS) * target * 60.0 / MAX_SPINDLE_SPEED)
    flutes = max(int(rng.integers(2, 5)), min_flutes)
    diameter = float(rng.choice((6e-3, 8e-3, 10e-3, 12e-3)))
    immersion = str(rng.choice(("slot", "up", "down")))
    coefficient = rng.uniform(0.8, 1.2)
    cutting = {
        "flutes": flutes,
        "diameter": diameter,
        "helix_angle": float(rng.choice((30.0, 35.0, 40.0))),
        "axial_depth": rng.uniform(0.1e-3, 0.5e-3),
        "feed_per_tooth": rng.uniform(20e-6, 50e-6),
        "Ktc": 796e6 * coefficient,
        "Krc": 168e6 * coefficient,
        "Kte": 27.7e3,
        "Kre": 30.8e3,
        "immersion": immersion,
        "radial_depth": None if immersion == "slot" else rng.uniform(0.2, 0.6) * diameter,
        "runout": rng.uniform(0.0, 5e-6),
        "runout_angle": rng.uniform(0.0, 360.0),
        "n_axial": 4,
        "spindle_speeds": [round(q * target * 60.0 / flutes) for q in TOOTH_PASS_RATIOS],
    }
    trajectory = {"start_position": 0.01, "dwell": 0.05, "acceleration": rng.uniform(0.5, 2.0),
                  "approach": 1e-3, "overrun": 1e-3, "cut_duration": 1.0}
    j_nominal = (mech["rotor"] + mech["coupling"] + mech["screw"]) * (1 + 0.04 * rng.normal())
    m_nominal = (load + sum(m for e, m in zip(mech["template"], mech["inertias"], strict=True)
                            if e == "nut")) * (1 + 0.06 * rng.normal())
    nominal = {
        "torque_constant": kt, "screw_lead": lead, "motor_inertia": j_nominal,
        "table_mass": m_nominal, "omega_cc": omega_design, "motor_counts_per_rev": counts,
        "linear_resolution": resolution,
        "source": f"{family_name(seed, index)} data sheet (catalog, drawings)",
    }
    preset = {
        "name": family_name(seed, index),
        "description": f"family {seed} member {index}: {' | '.join(mech['template'])},"
        f" first resonance {target:.0f} Hz",
        "plant": plant, "drive": drive, "encoders": encoders, "timing": timing,
        "controller": controller, "friction": friction, "cutting": cutting,
        "trajectory": trajectory,
        "sweep": {"f_start": 10.0, "f_stop": 1000.0, "duration": 12.0,
                  "velocity_amplitude": 0.1, "bsf": False},
        "dynamometer": {"noise_std": 0.3},
        "nominal": nominal,
    }
    facts = {"first_resonance": target, "scale": scale, "rigid_mass": rigid,
             "dob_inertia": j_nominal + m_nominal * r * r, "template": mech["template"]}
    return preset, facts


def _sweep_amplitude(config: StageConfig) -> float:
    """Velocity amplitude [m/s]: half the current limit above the loop, the limit at most.

    Also at most 5 mm of table motion at the sweep's start frequency (rigid body). With a
    softened velocity loop the command is mostly a current amplitude: the stage moves by
    what that current accelerates, not by the commanded velocity.
    """
    from cutforce.simulation.servo import loop_model

    f = np.geomspace(config.sweep.f_start, config.sweep.f_stop, 400)
    # current command per velocity command [A per m/s]
    gain = np.abs(loop_model(config, sweep=True).closed_loop_response(f))
    limit = config.drive.current_limit
    top = np.median(gain[f > 0.3 * config.sweep.f_stop])
    chain = config.plant.chain()
    thrust = config.drive.torque_constant / chain.R * gain[0]  # [N per m/s] at f_start
    travel = thrust / chain.rigid_mass() / (2.0 * math.pi * f[0]) ** 2  # [m per m/s]
    return float(min(limit / 2.0 / top, limit / gain.max(), 5e-3 / travel))


@functools.lru_cache(maxsize=64)
def family_toml(seed: int, index: int) -> str:
    """Preset TOML of member ``index`` of family ``seed`` (deterministic, cached).

    Raises
    ------
    ValueError
        If ``seed`` or ``index`` is negative.
    """
    from cutforce.simulation.servo import tune_controller

    if seed < 0 or index < 0:
        raise ValueError(f"family seed and index must be >= 0, got {seed}, {index}")
    preset, facts = _draw(seed, index)
    config = StageConfig.model_validate(preset)
    f_v = min(100.0, facts["first_resonance"] / 3.0)
    gains, sweep_settings, cut, sweep = tune_controller(
        config, dob_inertia=facts["dob_inertia"], max_bandwidth=f_v
    )
    config = config.model_copy(update={"controller": gains, "sweep": sweep_settings})
    config = config.model_copy(update={"sweep": config.sweep.model_copy(
        update={"velocity_amplitude": _sweep_amplitude(config)})})
    modes = config.plant.chain().resonance_frequencies()
    header = (
        f"Member {index} of the cutforce stage family {seed} (cutforce.simulation.family),",
        "drawn from catalog ranges of full-closed ball-screw axes; regenerate with",
        f"load_preset({family_name(seed, index)!r}). Everything but [nominal] is hidden truth.",
        f"Chain: {' | '.join(facts['template'])}; modes "
        + ", ".join(f"{m:.0f}" for m in modes) + " Hz (free chain).",
        f"Controller tuned for margins: cutting GM {cut.gain_margin_db:.1f} dB,"
        f" PM {cut.phase_margin_deg:.0f} deg, modulus {cut.modulus_margin:.2f},"
        f" crossover {cut.crossover_frequency:.0f} Hz; sweep GM {sweep.gain_margin_db:.1f} dB,"
        f" PM {sweep.phase_margin_deg:.0f} deg"
        + (" (current filters on)" if sweep_settings.bsf else "")
        + (f" (gains x {sweep_settings.gain_scale:g})" if sweep_settings.gain_scale < 1 else "")
        + ".",
    )
    return preset_toml(config, header)


def family_member(seed: int, index: int) -> StageConfig:
    """Return member ``index`` of family ``seed`` as a validated preset (from its TOML)."""
    return StageConfig.model_validate(tomllib.loads(family_toml(seed, index)))


def write_family(
    directory: str | os.PathLike[str], n_members: int, seed: int = 0
) -> list[Path]:
    """Write members 0 … ``n_members``−1 of family ``seed`` as ``family-<seed>-<k>.toml``.

    Returns
    -------
    list of Path
        The files, in member order.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for k in range(n_members):
        path = out / f"{family_name(seed, k)}.toml"
        atomic_write_text(path, family_toml(seed, k))
        paths.append(path)
    return paths
