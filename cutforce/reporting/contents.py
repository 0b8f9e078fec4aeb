"""What a report shows of the inputs it is given: one friction map per feed, error over speed.

:func:`display_maps` keeps one map per feed speed for the friction section;
:func:`sweep_from` turns scored cuts at two or more spindle speeds into the error-over-speed
section (paper Fig. 19) for cuts of any machine, not only the simulated study.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from cutforce.estimation import DEFAULT_DESIGN, CutComparison, SpindleSweepResult
from cutforce.friction import FrictionMap
from cutforce.methods import METHODS

__all__ = ["display_maps", "sweep_from"]

#: Preference among the maps of one feed: MEDOB (the paper's estimator), then the others.
_DISPLAY_RANK = {name: k for k, name in enumerate(("medob", "kalman", "dob", "thrust"))}


def display_maps(maps: Mapping[str, FrictionMap]) -> dict[str, FrictionMap]:
    """One map per feed speed for the friction section (MEDOB, lag on, preferred).

    The maps of the other estimators at the same feed show the same friction through
    another observer; drawing them all would hide the per-run detail.

    Parameters
    ----------
    maps : mapping of str to FrictionMap
        Label → map.

    Returns
    -------
    dict of str to FrictionMap
        One entry per feed (maps of unknown feed form one group).
    """
    groups: dict[float, list[tuple[str, FrictionMap]]] = {}
    for label, fm in maps.items():
        feed = fm.feed_speed
        key = math.nan if feed is None else round(math.log(feed), 1)
        groups.setdefault(key, []).append((label, fm))
    out = {}
    for items in groups.values():
        label, fm = min(items, key=lambda kv: (_DISPLAY_RANK.get(kv[1].method, len(METHODS)),
                                              not kv[1].lag_compensation))
        out[label] = fm
    return out


def sweep_from(cases: Sequence[CutComparison], name: str) -> SpindleSweepResult | None:
    """Error over spindle speed from scored cuts at two or more distinct speeds, else None.

    Parameters
    ----------
    cases : sequence of CutComparison
        Scored (or unscored) cuts; those without a reference or a spindle speed are left
        out.
    name : str
        The machine, shown as the result's ``preset``.

    Returns
    -------
    SpindleSweepResult or None
        Ordered by speed; ``seed`` is −1 (not a simulated study); the friction deviation
        is that of the map each estimate used.
    """
    scored = [c for c in cases if c.has_reference and c.spindle_speed is not None]
    speeds = [c.spindle_speed for c in scored]
    if len(set(speeds)) < 2 or len(set(speeds)) != len(speeds):
        return None
    ordered = sorted(scored, key=lambda c: float(c.spindle_speed or 0.0))
    return SpindleSweepResult(preset=name, records=tuple(r for c in ordered
                                                         for r in c.sweep_records()),
                              cut_duration=None, seed=-1, design=DEFAULT_DESIGN,
                              stage_source="")
