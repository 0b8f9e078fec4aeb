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
    "chattered_normal_parts",
    "chipping_table",
    "false_alarms",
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
    """Per speed: chatter latency from the true onset, frequency error, stable-part alarms.

    The simulator's truth says whether a part chattered (onset) and at what frequency (the
    tool's vibration, dominated by the member of the chatter family ``f_c + k·f_tp`` nearest
    the mode). The force carries the whole family and its strongest member need not be that
    one: ``max_family_error`` is the error to the nearest member, for the explanation only.
    A chatter alarm detected before the true onset is no detection of it (the axis ringing
    at an entry, say): those are counted as ``alarms_before_onset``, and the detection is
    the first alarm from the onset on.
    """
    rows = []
    for speed in result.speeds:
        loud = [r for r in result.of("chatter") if r.spindle_speed == speed]
        quiet = [r for r in result.of("stable") if r.spindle_speed == speed]
        if not loud and not quiet:
            continue
        lat, err, family, early = [], [], [], 0
        chattered = [r for r in loud if (r.chatter or {}).get("onset") is not None]
        for r in chattered:
            onset = r.chatter["onset"]
            alarms = [e for e in r.events if e.kind == "chatter"]
            hits = [e for e in alarms if e.detected_at >= onset]
            early += len(alarms) - len(hits)
            if hits:
                first = min(hits, key=lambda e: e.detected_at)
                lat.append(first.detected_at - onset)
                f, f_c = first.data["frequency"], r.chatter["frequency"]
                err.append(abs(f / f_c - 1.0))
                f_tp = r.flutes * r.spindle_speed / 60.0
                family.append(abs(f - f_c - f_tp * round((f - f_c) / f_tp)) / f_c)
        limit = loud[0].chatter["stability_limit"] if loud and loud[0].chatter else math.nan
        rows.append({
            "spindle_speed": speed, "chatter_parts": len(loud),
            "truth_chattered": len(chattered), "detected": len(lat),
            "max_latency": max(lat, default=math.nan),
            "median_latency": float(np.median(lat)) if lat else math.nan,
            "max_frequency_error": max(err, default=math.nan),
            "max_family_error": max(family, default=math.nan), "limit_depth": limit,
            "alarms_before_onset": early,
            "stable_parts": len(quiet),
            "stable_by_truth": sum((r.chatter or {}).get("onset") is None for r in quiet),
            "stable_chatter_alarms": sum(e.kind == "chatter" for r in quiet for e in r.events),
        })  # fmt: skip
    return rows


TEACH_IN_CHECKS = (("missing-tool", "air_cut"), ("deep", "envelope"), ("overload", "overload"))


def teach_in_table(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """Missing tool, deeper cut and overload parts: whether the expected event came."""
    rows = []
    for label, kind in TEACH_IN_CHECKS:
        for r in result.of(label):
            hits = [e for e in r.events if e.kind == kind]
            kinds = sorted({e.kind for e in r.events})
            rows.append({"label": label, "spindle_speed": r.spindle_speed, "expected": kind,
                         "found": bool(hits), "kinds": kinds})  # fmt: skip
    return rows


def wear_table(result: MonitoringStudyResult) -> list[dict[str, Any]]:
    """Return, per part of the wear series, its wear event (drift, projected limit part).

    Parts are numbered in the series, taught parts included (the event counts the parts of
    its trend, which begins after them).
    """
    rows = []
    series = result.of("wear")
    taught = sum(r.teach for r in series)
    for k, r in enumerate(series):
        e = next((x for x in r.events if x.kind == "wear"), None)
        proj = None if e is None else e.data.get("projected_part")
        rows.append({
            "part": k + 1, "teach": r.teach, "drift": None if e is None else e.value,
            "projected_part": None if proj is None else proj + taught,
            "other_events": sorted({x.kind for x in r.events if x.kind != "wear"}),
        })  # fmt: skip
    return rows


def _table(head: list[str], rows: list[list[str]]) -> list[str]:
    out = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    return out + ["| " + " | ".join(row) + " |" for row in rows]


def _f(value: float, fmt: str) -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, fmt)


def format_report(result: MonitoringStudyResult) -> str:
    """All tables as markdown (for the command line, the README and the report)."""
    lines = [f"Monitoring study: preset {result.preset}, estimator {result.method},"
             f" {len(result.records)} parts, {result.elapsed:.0f} s.", ""]  # fmt: skip
    lines.append("Breakage (latency from the break to the alarm, estimator delay included):")
    lines += _table(
        ["speed", "trials", "detected", "<= 1 rev", "median [rev]", "max [rev]",
         "max [tooth periods]", "alarms before"],
        [[f"{r['spindle_speed']:.0f}", str(r["trials"]), str(r["detected"]),
          str(r["within_1_revolution"]), _f(r["median_revolutions"], ".2f"),
          _f(r["max_revolutions"], ".2f"), _f(r["max_tooth_periods"], ".2f"),
          str(r["early_alarms"])] for r in breakage_table(result)],
    )  # fmt: skip
    lines += ["", "Chipping of f_z/3:"]
    lines += _table(
        ["speed", "trials", "detected", "<= 3 rev", "median [rev]", "max [rev]", "alarms before"],
        [[f"{r['spindle_speed']:.0f}", str(r["trials"]), str(r["detected"]),
          str(r["within_3_revolutions"]), _f(r["median_revolutions"], ".2f"),
          _f(r["max_revolutions"], ".2f"), str(r["early_alarms"])]
         for r in chipping_table(result)],
    )  # fmt: skip
    chips = smallest_chip(result)
    if chips:
        fractions = sorted({f for r in chips for f in r["rates"]})
        lines += ["", f"Chips detected within {DETECTION_WINDOW_REVOLUTIONS} revolutions"
                      " (share of trials, by radius loss / f_z):"]  # fmt: skip
        lines += _table(
            ["speed", *[f"{f:g}" for f in fractions], "smallest always found"],
            [[f"{r['spindle_speed']:.0f}",
              *[_f(100 * r["rates"].get(f, math.nan), ".0f") for f in fractions],
              _f(r["smallest_fraction"], "g")] for r in chips],
        )  # fmt: skip
    fa = false_alarms(result)
    lines += ["", f"Normal cutting: {fa['hours']:.3f} h in {fa['parts']} parts,"
                  f" {fa['alarms']} alarms {fa['by_kind']}."]  # fmt: skip
    loud = chattered_normal_parts(result)
    if loud:
        where = sorted({(r.program, r.spindle_speed) for r in loud})
        lines.append(f"({len(loud)} parts meant as normal chattered by the truth and are not"
                     f" counted: {where}.)")  # fmt: skip
    lines += [f"- {e['program']} {e['spindle_speed']:.0f}: {e['kind']} at {e['time']:.3f} s,"
              f" {e['detail']}" for e in fa["events"][:30]]  # fmt: skip
    lines += ["", "Chatter (4-flute slot at 1.5x the analytic limit; stable parts at"
                  f" {result.settings.get('stable_ratio', '')}x):"]  # fmt: skip
    lines += _table(
        ["speed", "limit [mm]", "chattered", "detected", "max latency [ms]",
         "max frequency error [%]", "modulo tooth pass [%]", "alarms before onset",
         "stable (truth)", "alarms on stable"],
        [[f"{r['spindle_speed']:.0f}", _f(r["limit_depth"] * 1e3, ".2f"),
          f"{r['truth_chattered']}/{r['chatter_parts']}", str(r["detected"]),
          _f(r["max_latency"] * 1e3, ".0f"), _f(r["max_frequency_error"] * 100, ".2f"),
          _f(r["max_family_error"] * 100, ".2f"), str(r["alarms_before_onset"]),
          f"{r['stable_by_truth']}/{r['stable_parts']}", str(r["stable_chatter_alarms"])]
         for r in chatter_table(result)],
    )  # fmt: skip
    lines += ["", "Teach-in checks:"]
    lines += [f"- {r['label']} {r['spindle_speed']:.0f}: {r['expected']}"
              f" {'found' if r['found'] else 'MISSED'} (events {r['kinds']})"
              for r in teach_in_table(result)]  # fmt: skip
    wear = [r for r in wear_table(result) if not r["teach"]]
    if wear:
        lines += ["", "Wear series (cutting level over the reference):"]
        for r in wear:
            proj = r["projected_part"]
            known = proj is not None and math.isfinite(proj)
            tail = f", limit at part {proj:.0f}" if known else ""
            drift = "-" if r["drift"] is None else f"+{r['drift'] * 100:.0f} %{tail}"
            lines.append(f"- part {r['part']}: {drift}")
    return "\n".join(lines)
