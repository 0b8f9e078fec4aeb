"""Friction maps for the commands: built from checked idle runs, checked against an estimate.

:func:`build_friction_map` refuses idle runs that do not share one trajectory
(:func:`~cutforce.pipeline.motion.check_idle_trajectory`) and records how the map was made
(``info["cutforce"]``); :func:`check_friction` refuses the map for another method or lag
setting.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from collections.abc import Sequence
from typing import Any

from cutforce._version import __version__
from cutforce.friction.map import FrictionMap
from cutforce.pipeline.motion import DIRECTION_LABEL, check_idle_trajectory
from cutforce.stage import StageParameters
from cutforce.studies.design import DEFAULT_DESIGN, EstimatorDesign
from cutforce.trace import Trace

__all__ = ["build_friction_map", "check_friction", "stage_fingerprint"]


def stage_fingerprint(stage: StageParameters) -> str:
    """Short hash of the stage values (``source`` left out), to recognise a stage again."""
    values = {k: v for k, v in stage.to_dict().items() if k != "source"}
    text = json.dumps(values, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def build_friction_map(
    traces: Sequence[Trace],
    stage: StageParameters,
    *,
    discard: int = 2,
    method: str = "medob",
    options: dict[str, Any] | None = None,
    design: EstimatorDesign = DEFAULT_DESIGN,
    stage_label: str = "",
) -> FrictionMap:
    """Check that idle runs share a trajectory and build the friction map from them.

    ``traces`` are the idle runs in the order they were made, the first ``discard`` left
    out of the mean; ``method`` and ``options``
    (:func:`~cutforce.pipeline.estimator.observer_options`; default: the
    design's LPF with lag compensation) are those the estimate will use; ``design`` gives
    bin width, speed fraction and velocity cutoff. The map's ``info["cutforce"]`` records
    inputs, stage (``stage_label``, the stage file), method, lag setting, sample period
    and each run's feed motion.
    """
    options = dict(options) if options is not None else {**design.observer_options(),
                                                         "lag_compensation": True}
    motions = check_idle_trajectory(traces)
    fmap = FrictionMap.from_idle_runs(
        traces, stage, discard=discard, method=method, **design.friction_options(), **options
    )
    record = {
        "inputs": [t.meta.source or "" for t in traces],
        "stage": stage_label or stage.source,
        "stage_fingerprint": stage_fingerprint(stage),
        "method": method,
        "lag_compensation": bool(options.get("lag_compensation", True)),
        "sample_period": traces[0].sample_period,
        "design": design.to_dict(),
        "feed_motion": [
            {"feed_speed": m.feed_speed,
             "ranges": {DIRECTION_LABEL[d]: list(r) for d, r in m.ranges.items()}}
            for m in motions
        ],
        "version": __version__,
    }
    return dataclasses.replace(fmap, info={**fmap.info, "cutforce": record})


def check_friction(
    fmap: FrictionMap,
    method: str,
    options: dict[str, Any],
    stage: StageParameters,
    label: str = "friction map",
) -> list[str]:
    """Refuse a friction map made for another estimator; return warnings for lesser mismatches.

    A map holds what *its* observer outputs while idling (T̂_fric/R + F̂_fric through that
    method, lag setting and LPF), so a ``ValueError`` refuses another ``method`` or
    lag-compensation setting (``options``). Another LPF or another ``stage`` only warns: at
    constant feed they change the friction level little. ``label`` names the map file.
    """
    if fmap.method != method:
        raise ValueError(
            f"{label}: the friction map was made with method {fmap.method!r}, the estimate uses"
            f" {method!r}: build a map for it (cutforce friction --method {method}) or"
            f" estimate with --method {fmap.method}"
        )
    recorded = fmap.info.get("observer", {})
    lag = bool(options.get("lag_compensation", True))
    if bool(recorded.get("lag_compensation", True)) != lag:
        if lag:
            fix = ("estimate with --no-lag-compensation as well, or build the map again"
                   " without --no-lag-compensation")
        else:
            fix = ("estimate without --no-lag-compensation, or build the map again with"
                   " --no-lag-compensation")
        raise ValueError(
            f"{label}: the friction map was made {'without' if lag else 'with'} phase-lag"
            f" compensation but the estimate runs {'with' if lag else 'without'} it: {fix}"
        )
    warnings = []
    for key in ("cutoff", "order"):
        if key in recorded and key in options and recorded[key] != options[key]:
            warnings.append(f"{label}: made with observer {key} {recorded[key]!r}, the"
                            f" estimate uses {options[key]!r}")
    made_for = fmap.info.get("cutforce", {}).get("stage_fingerprint")
    if made_for is not None and made_for != stage_fingerprint(stage):
        stage_file = fmap.info.get("cutforce", {}).get("stage", "another stage")
        warnings.append(f"{label}: made with other stage parameters ({stage_file}); build it"
                        " again with this stage file if the stage was identified anew")
    return warnings
