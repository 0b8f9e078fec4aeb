"""Scores of the monitoring study: latencies, detection rates, false alarms, the tables.

Every function takes a :class:`~cutforce.studies.monitoring.MonitoringStudyResult` and reads
the simulator's truth only now, to score what the monitors reported without it.
"""

from __future__ import annotations

import math
from collections import Counter
from typing import Any

import numpy as np

from cutforce.studies.monitoring import MonitoringStudyResult, PartRecord

__all__ = [
    "DETECTION_WINDOW_REVOLUTIONS",
    "breakage_table",
    "chatter_table",
    "chipping_table",
    "false_alarms",
    "chattered_normal_parts",
    "format_report",
    "normal_parts",
    "smallest_chip",
    "teach_in_table",
    "wear_table",
]

#: A tool event counts as detected when an event of its kind comes within this many
#: revolutions (the latency targets are judged separately).
DETECTION_WINDOW_REVOLUTIONS = 40


def _first_after(record: PartRecord, kinds: tuple[str, ...], t0: float) -> Any:
    """First event of ``kinds`` detected at or after ``t0`` within the detection window."""
    window = DETECTION_WINDOW_REVOLUTIONS * record.revolution
    hits = [e for e in record.events if e.kind in kinds and t0 <= e.detected_at <= t0 + window]
    return min(hits, key=lambda e: e.detected_at) if hits else None


def _early(record: PartRecord, t0: float) -> int:
    """Events detected before the tool event: false alarms in an event part."""
    return sum(e.detected_at < t0 for e in record.events)


def breakage_table(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """Per speed: breakage trials, detections and latencies (revolutions, tooth periods)."""
    rows = []
    for speed in result.speeds:
        recs = [r for r in result.of("breakage") if r.spindle_speed == speed]
        if not recs:
            continue
        lat, early, as_breakage = [], 0, 0
        for r in recs:
            t0 = r.truth_events[0]["time"]
            hit = _first_after(r, ("breakage", "chipping"), t0)
            early += _early(r, t0)
            if hit is not None:
                lat.append((hit.detected_at - t0) / r.revolution)
                as_breakage += hit.kind == "breakage"
        rows.append(_latency_row(speed, recs, lat, early) | {"as_breakage": as_breakage})
    return rows


def _latency_row(speed: float, recs: list[PartRecord], lat: list[float], early: int) -> dict:
    z = recs[0].flutes
    arr = np.array(lat) if lat else np.array([math.nan])
    return {
        "spindle_speed": speed,
        "trials": len(recs),
        "detected": len(lat),
        "median_revolutions": float(np.median(arr)),
        "max_revolutions": float(np.max(arr)),
        "max_tooth_periods": float(np.max(arr) * z),
        "within_1_revolution": int(np.sum(arr <= 1.0)),
        "within_3_revolutions": int(np.sum(arr <= 3.0)),
        "early_alarms": early,
    }


def chipping_table(result: MonitoringStudyResult, fraction: float = 1 / 3) -> list[dict]:
    """Per speed: chipping of ``fraction``·f_z: detections and latencies."""
    rows = []
    for speed in result.speeds:
        recs = [r for r in result.of("chipping") if r.spindle_speed == speed
                and math.isclose(r.truth_events[0]["radius_loss"], fraction * r.feed_per_tooth,
                                 rel_tol=1e-6)]  # fmt: skip
        if not recs:
            continue
        lat, early = [], 0
        for r in recs:
            t0 = r.truth_events[0]["time"]
            hit = _first_after(r, ("chipping", "breakage"), t0)
            early += _early(r, t0)
            if hit is not None:
                lat.append((hit.detected_at - t0) / r.revolution)
        rows.append(_latency_row(speed, recs, lat, early))
    return rows


def smallest_chip(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """Per speed: detection rate per chip size, and the smallest size always detected.

    Detected: a chipping (or breakage) event within ``DETECTION_WINDOW_REVOLUTIONS``; the
    false alarms that bound the curve are those of :func:`false_alarms`.
    """
    rows = []
    for speed in result.speeds:
        sizes: dict[float, list[bool]] = {}
        for r in result.of("chipping"):
            if r.spindle_speed != speed:
                continue
            frac = round(r.truth_events[0]["radius_loss"] / r.feed_per_tooth, 4)
            t0 = r.truth_events[0]["time"]
            sizes.setdefault(frac, []).append(_first_after(r, ("chipping", "breakage"), t0)
                                              is not None)  # fmt: skip
        if not sizes:
            continue
        rates = {f: sum(v) / len(v) for f, v in sorted(sizes.items())}
        always = [f for f in rates if all(rates[g] == 1.0 for g in rates if g >= f)]
        rows.append({"spindle_speed": speed, "rates": rates,
                     "smallest_fraction": min(always) if always else math.nan})  # fmt: skip
    return rows


def normal_parts(result: MonitoringStudyResult) -> list[PartRecord]:
    """Return the parts of normal cutting.

    Legitimate programs and chatter-program parts at the stable depth, less any part (with
    a tool mode) that the simulator's truth says chattered after all.
    """
    return [r for r in result.records if r.label in ("normal", "stable")
            and (r.chatter or {}).get("onset") is None]  # fmt: skip


def chattered_normal_parts(result: MonitoringStudyResult) -> list[PartRecord]:
    """Parts meant as normal cutting that chattered by the simulator's truth (not counted)."""
    return [r for r in result.records if r.label in ("normal", "stable")
            and (r.chatter or {}).get("onset") is not None]  # fmt: skip


def false_alarms(result: MonitoringStudyResult) -> dict[str, Any]:
    """Events on normal cutting (:func:`normal_parts`), and its hours."""
    recs = normal_parts(result)
    kinds: Counter[str] = Counter()
    listing = []
    for r in recs:
        for e in r.events:
            kinds[e.kind] += 1
            listing.append({"program": r.program, "spindle_speed": r.spindle_speed,
                            "kind": e.kind, "time": e.time, "detail": e.detail})  # fmt: skip
    hours = sum(r.cutting_time for r in recs) / 3600.0
    by_program: Counter[str] = Counter()
    for r in recs:
        by_program[r.program] += len(r.events)
    return {"hours": hours, "parts": len(recs), "alarms": sum(kinds.values()),
            "by_kind": dict(kinds), "by_program": dict(by_program), "events": listing}  # fmt: skip


def chatter_table(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """Per speed: chatter detection latency from the true onset, frequency error, and chatter
    alarms on the stable parts (the truth says whether a part chattered)."""
    rows = []
    for speed in result.speeds:
        loud = [r for r in result.of("chatter") if r.spindle_speed == speed]
        quiet = [r for r in result.of("stable") if r.spindle_speed == speed]
        if not loud and not quiet:
            continue
        lat, err = [], []
        onset_missing = 0
        for r in loud:
            onset = (r.chatter or {}).get("onset")
            if onset is None:
                onset_missing += 1
                continue
            hits = [e for e in r.events if e.kind == "chatter"]
            if hits:
                e = min(hits, key=lambda e: e.detected_at)
                lat.append(e.detected_at - onset)
                f_true = r.chatter["frequency"]
                err.append(abs(e.data["frequency"] / f_true - 1.0) if f_true else math.nan)
        stable_chatter = sum(
            1 for r in quiet for e in r.events if e.kind == "chatter"
        )
        stable_true = sum(1 for r in quiet if (r.chatter or {}).get("onset") is None)
        rows.append({
            "spindle_speed": speed, "chatter_parts": len(loud), "truth_chattered": len(loud) - onset_missing,
            "detected": len(lat), "max_latency": max(lat) if lat else math.nan,
            "median_latency": float(np.median(lat)) if lat else math.nan,
            "max_frequency_error": max(err) if err else math.nan,
            "limit_depth": loud[0].chatter["stability_limit"] if loud and loud[0].chatter else math.nan,
            "stable_parts": len(quiet), "stable_by_truth": stable_true,
            "stable_chatter_alarms": stable_chatter,
        })  # fmt: skip
    return rows


def teach_in_table(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """Missing tool, deep cut and overload parts: which event came first after teach-in."""
    rows = []
    for label, kind in (("missing-tool", "air_cut"), ("deep", "envelope"), ("overload", "overload")):
        for r in result.of(label):
            kinds = sorted({e.kind for e in r.events})
            first = min((e for e in r.events if e.kind == kind), key=lambda e: e.detected_at,
                        default=None)  # fmt: skip
            rows.append({"label": label, "spindle_speed": r.spindle_speed, "expected": kind,
                         "found": first is not None, "kinds": kinds,
                         "latency": None if first is None else first.detected_at - first.time})  # fmt: skip
    return rows


def wear_table(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """The wear series: per monitored part the wear events (drift, slope, projection)."""
    rows = []
    for k, r in enumerate(result.of("wear")):
        wear = [e for e in r.events if e.kind == "wear"]
        e = wear[0] if wear else None
        rows.append({"part": k + 1, "teach": r.teach,
                     "drift": None if e is None else e.value,
                     "projected_part": None if e is None else e.data.get("projected_part"),
                     "other_events": sorted({x.kind for x in r.events if x.kind != "wear"})})  # fmt: skip
    return rows


def format_report(result: MonitoringStudyResult) -> str:
    """All tables as plain text (for the command line and the README)."""
    lines = [f"monitoring study: preset {result.preset}, estimator {result.method},"
             f" {len(result.records)} parts, {result.elapsed:.0f} s"]  # fmt: skip
    lines.append("\nbreakage (latency from the break to the alarm, estimator delay included)")
    lines.append(" speed  trials  detected  <=1 rev  median rev  max rev  max tooth  early")
    for r in breakage_table(result):
        lines.append(f"{r['spindle_speed']:6.0f} {r['trials']:7d} {r['detected']:9d}"
                     f" {r['within_1_revolution']:8d} {r['median_revolutions']:11.2f}"
                     f" {r['max_revolutions']:8.2f} {r['max_tooth_periods']:10.2f}"
                     f" {r['early_alarms']:6d}")  # fmt: skip
    lines.append("\nchipping of f_z/3")
    lines.append(" speed  trials  detected  <=3 rev  median rev  max rev  early")
    for r in chipping_table(result):
        lines.append(f"{r['spindle_speed']:6.0f} {r['trials']:7d} {r['detected']:9d}"
                     f" {r['within_3_revolutions']:8d} {r['median_revolutions']:11.2f}"
                     f" {r['max_revolutions']:8.2f} {r['early_alarms']:6d}")  # fmt: skip
    lines.append("\nsmallest chip detected (fraction of f_z: detection rate)")
    for r in smallest_chip(result):
        rates = "  ".join(f"{f:g}:{v:.0%}" for f, v in r["rates"].items())
        lines.append(f"{r['spindle_speed']:6.0f}  smallest {r['smallest_fraction']:g}   {rates}")
    fa = false_alarms(result)
    lines.append(f"\nnormal cutting: {fa['hours']:.3f} h in {fa['parts']} parts,"
                 f" {fa['alarms']} alarms {fa['by_kind']}")  # fmt: skip
    loud = chattered_normal_parts(result)
    if loud:
        lines.append(f"   ({len(loud)} parts meant as normal chattered by the truth and are not"
                     f" counted: {sorted({(r.program, r.spindle_speed) for r in loud})})")  # fmt: skip
    for e in fa["events"][:20]:
        lines.append(f"   {e['program']} {e['spindle_speed']:.0f}: {e['kind']} at {e['time']:.3f} s"
                     f" - {e['detail']}")  # fmt: skip
    lines.append("\nchatter (4-flute slot, 1.5x / 0.3x the analytic limit)")
    lines.append(" speed  parts  chattered  detected  max latency ms  max f error %  stable  alarms")
    for r in chatter_table(result):
        lines.append(f"{r['spindle_speed']:6.0f} {r['chatter_parts']:6d} {r['truth_chattered']:10d}"
                     f" {r['detected']:9d} {r['max_latency'] * 1e3:15.1f}"
                     f" {r['max_frequency_error'] * 100:14.2f} {r['stable_by_truth']:4d}/"
                     f"{r['stable_parts']:<2d} {r['stable_chatter_alarms']:6d}")  # fmt: skip
    lines.append("\nteach-in checks")
    for r in teach_in_table(result):
        lines.append(f"   {r['label']:12s} {r['spindle_speed']:6.0f}: {r['expected']}"
                     f" {'found' if r['found'] else 'MISSED'} (events {r['kinds']})")  # fmt: skip
    wear = wear_table(result)
    if wear:
        lines.append("\nwear series (drift of the cutting level over the reference)")
        for r in wear:
            if r["teach"]:
                continue
            d = "-" if r["drift"] is None else f"+{r['drift'] * 100:.0f} %"
            p = r["projected_part"]
            lines.append(f"   part {r['part']:2d}: {d}"
                         + ("" if p is None or not math.isfinite(p) else f", limit at part {p:.0f}"))
    return "\n".join(lines)
