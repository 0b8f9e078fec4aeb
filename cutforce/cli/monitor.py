"""``cutforce monitor``: traces (or estimate files) → tool-monitor events as JSON lines.

Usage::

    cutforce monitor TRACE... --machine M --stage S [--friction F] [--method kalman|medob]
        --spindle-speed RPM --flutes Z [--force-limit N]
        [--reference GOOD_TRACE... [--save-reference REF.json] | --reference-file REF.json]
        [--resample hold|linear] -o events.jsonl [--report report.html]
    cutforce monitor --reference GOOD_TRACE... --save-reference REF.json ...  (teach only)

Each input is estimated as ``cutforce estimate`` does it, or read as an estimate file
(:mod:`cutforce.monitoring.inputs`: how its table position is found), then monitored
(:mod:`cutforce.monitoring`). ``--reference`` files are good parts of the same program:
monitored first without a reference (first-part mode: breakage, chipping, chatter,
overload) and taught (:class:`~cutforce.monitoring.TeachIn`); the TRACEs are then monitored
against them as well (envelopes, air cut, wear trend over the TRACEs in the order given).
``--save-reference`` writes what was taught (:meth:`~cutforce.monitoring.TeachIn.save`,
atomically, after every input was monitored); ``--reference-file`` monitors the TRACEs
against such a file instead of good traces: it is checked as taught references are (another
spindle speed, flute count or path is refused with the reason), and a damaged or foreign
file is refused with one line naming it.

The events file has one JSON object per line, for references and parts alike:
``time`` [s, on the input's clock: when it happened in the cut], ``kind``, ``severity``,
``value``, ``threshold``, ``detail``, ``detected_at`` [s] and ``data`` (named figures, with
``unit``, and ``file`` and ``role``: which input, ``reference`` or ``part``). It is written
after every input was monitored, atomically: a failing run leaves no events file (and no
report). Exit 0 when everything was monitored, alarms or not; 1 on bad input (one
``error: ...`` line naming the file and the column, or why a reference was refused).
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import click
from rich.console import Console
from rich.markup import escape
from rich.table import Table

from cutforce.cli.common import (
    TraceProgress,
    command_line,
    fail_on_error,
    load_estimator,
    machine_option,
    method_option,
    resample_option,
    stage_option,
    stderr,
    warn,
)

if TYPE_CHECKING:
    from cutforce.monitoring import MonitorEvent, MonitorResult, TeachIn

__all__ = ["monitor_command", "monitor_table"]

_KINDS = ("breakage", "chipping", "chatter", "overload", "air_cut", "envelope", "wear")


@dataclasses.dataclass(frozen=True)
class _Done:
    name: str
    role: str
    result: MonitorResult
    duration: float
    warnings: tuple[str, ...]


def monitor_table(done: Sequence[_Done]) -> Table:
    """Tabulate a monitor run: per file its role, duration and events per kind.

    Parameters
    ----------
    done : sequence
        The monitored files (references first).

    Returns
    -------
    rich.table.Table
    """
    kinds = [k for k in _KINDS if any(d.result.of_kind(k) for d in done)]
    table = Table(caption="events per kind (alarms in red); warnings above the table")
    table.add_column("file", overflow="fold")
    table.add_column("role")
    table.add_column("duration [s]", justify="right")
    for kind in kinds:
        table.add_column(kind, justify="right")
    table.add_column("verdict")
    for d in done:
        cells = []
        for kind in kinds:
            events = d.result.of_kind(kind)
            alarms = sum(e.severity == "alarm" for e in events)
            text = str(len(events)) if events else "-"
            cells.append(f"[red]{text}[/red]" if alarms else text)
        alarms = [e for e in d.result.events if e.severity == "alarm"]
        verdict = (f"[bold red]ALARM[/bold red] ({alarms[0].kind} at {alarms[0].time:.3f} s)"
                   if alarms else "ok" if not d.result.events else "warnings")  # fmt: skip
        table.add_row(escape(d.name), d.role, f"{d.duration:.3g}", *cells, verdict)
    return table


def _tagged(events: Sequence[MonitorEvent], name: str, role: str) -> list[MonitorEvent]:
    return [dataclasses.replace(e, data={**e.data, "file": name, "role": role}) for e in events]


@click.command("monitor")
@click.argument("traces", nargs=-1, type=click.Path(path_type=Path))
@machine_option()
@stage_option()
@click.option("--friction", "friction_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Friction map written by cutforce friction (same --method).")
@method_option("Observer (the monitors were designed and measured on kalman; MEDOB's"
               " estimate is noisier per tooth and may leave the tooth detectors unarmed).",
               default="kalman")
@click.option("--spindle-speed", required=True, type=click.FloatRange(min=0, min_open=True),
              metavar="RPM", help="Spindle speed [min^-1] of the program (checked against"
              " the force's tooth pass: a warning above 2 %).")
@click.option("--flutes", required=True, type=click.IntRange(min=1), metavar="Z",
              help="Flutes of the tool.")
@click.option("--force-limit", type=click.FloatRange(min=0, min_open=True), metavar="N",
              help="Overload alarm above this |force| [N] (default: no overload monitor).")
@click.option("--reference", "references", multiple=True,
              type=click.Path(path_type=Path), metavar="GOOD_TRACE",
              help="A good part of the same program (repeat for several): taught, and the"
              " TRACEs monitored against it (envelopes, air cut, wear). One of another path"
              " or program is refused.")
@click.option("--save-reference", "save_reference",
              type=click.Path(dir_okay=False, path_type=Path), metavar="REF.json",
              help="Write what the --reference traces taught to this file (JSON), to monitor"
              " later parts with --reference-file. Without TRACEs: teach only.")
@click.option("--reference-file", "reference_file",
              type=click.Path(dir_okay=False, path_type=Path), metavar="REF.json",
              help="A reference written by --save-reference: the TRACEs are monitored against"
              " it instead of good traces (same checks: another spindle speed, flute count or"
              " path is refused).")
@resample_option()
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path),
              help="Events file to write (JSON lines); needed unless only teaching.")
@click.option("--report", "report_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Also write a self-contained HTML report: the force with the events"
              " marked, the envelope when a reference is given.")
@click.pass_context
def monitor_command(
    ctx: click.Context,
    traces: tuple[Path, ...],
    machine_path: Path,
    stage_path: Path,
    friction_path: Path | None,
    method: str,
    spindle_speed: float,
    flutes: int,
    force_limit: float | None,
    references: tuple[Path, ...],
    save_reference: Path | None,
    reference_file: Path | None,
    resample: str | None,
    output: Path | None,
    report_path: Path | None,
) -> None:
    """Monitor each TRACE for breakage, chipping, chatter, overload, air cut and wear.

    TRACE is a logged trace (estimated as cutforce estimate does it) or an estimate file
    written by cutforce estimate. Events go to -o as JSON lines (time, kind, severity,
    value, threshold, detail, detected_at, data). Exit 0 when every input was monitored,
    alarms or not; 1 on bad input, and then nothing is written. --reference GOOD traces are
    taught first; --save-reference keeps what they taught, --reference-file uses it later.
    """
    from cutforce.machine import load_machine
    from cutforce.monitoring import (
        DEFAULT_CONFIG,
        ProcessInfo,
        TeachIn,
        WearTrend,
        monitor_estimate,
        read_monitor_input,
        write_events,
    )
    from cutforce.monitoring.inputs import is_estimate_file

    console, err = Console(), stderr()
    if reference_file is not None and references:
        raise click.UsageError("--reference-file replaces --reference: give one of them")
    if save_reference is not None and not references:
        raise click.UsageError("--save-reference needs --reference GOOD_TRACE (what to teach)")
    if not traces and save_reference is None:
        raise click.UsageError("missing TRACE (or teach only: --reference ... --save-reference)")
    if traces and output is None:
        raise click.UsageError("missing -o/--output (the events file)")
    inputs = [(p, "reference") for p in references] + [(p, "part") for p in traces]
    written = (output, report_path, save_reference)
    for path in written:
        if path is not None and path.resolve() in {p.resolve() for p, _ in inputs}:
            raise click.BadParameter(f"{path}: it is one of the inputs")
    with fail_on_error():
        for path in written:
            if path is not None and not path.absolute().parent.is_dir():
                raise FileNotFoundError(f"{path}: directory {str(path.parent)!r} does not exist")
        # estimate files were estimated already: the stage and the friction map are for traces
        stage = settings = fmap = None
        if all(is_estimate_file(p) for p, _ in inputs):
            machine = load_machine(machine_path)
        else:
            files = load_estimator(machine_path, stage_path, friction_path, method, err)
            machine, stage, settings, fmap = (files.machine, files.stage, files.settings,
                                              files.friction)  # fmt: skip
        process = ProcessInfo(spindle_speed, flutes, force_limit)
        done: list[_Done] = []
        kept = []  # (input, MonitorFile) for the report
        reference: TeachIn | None = None
        wear: WearTrend | None = None
        refs = ", ".join(map(str, references))
        taught_notes: list[str] = []
        if reference_file is not None:  # taught before: the same checks as fresh references
            reference = TeachIn.load(reference_file, DEFAULT_CONFIG)
            refs = str(reference_file)
            try:
                reference.check(process)
            except ValueError as exc:
                raise ValueError(f"{reference_file}: {exc}") from None
            wear = WearTrend(reference, DEFAULT_CONFIG)
        with TraceProgress(err, "monitoring") as progress:
            for k, (path, role) in enumerate(inputs):
                if role == "part" and references and reference is None:
                    reference = _teach(done, references, taught_notes)
                    wear = WearTrend(reference, DEFAULT_CONFIG)
                read = read_monitor_input(path, machine, stage, settings, fmap, resample)
                notes = list(read.warnings)
                if not read.has_path and role == "reference":
                    raise ValueError(f"{path}: a reference needs the table position (an"
                                     " estimate file without it cannot be taught)")
                use = reference if read.has_path else None
                try:
                    result = monitor_estimate(read.data, process,
                                              sample_period=read.sample_period,
                                              reference=use, wear=wear if use else None,
                                              delay=read.delay)  # fmt: skip
                except ValueError as exc:
                    raise ValueError(f"{path}: {exc} (reference {refs})") from None
                notes += [f"{path}: {w}" for w in result.warnings]
                if role == "reference":  # chatter alarms are judged against the others
                    alarms = [e for e in result.events
                              if e.severity == "alarm" and e.kind != "chatter"]  # fmt: skip
                    if alarms:
                        raise ValueError(_not_good(path, alarms[0]))
                    speed = result.speed_check
                    if speed is not None and speed.off:
                        # its teeth were cut into windows of another speed: nothing to teach
                        raise ValueError(f"{path}: not a good part to teach at this speed:"
                                         f" {speed.warning} (check --spindle-speed)")
                duration = float(read.data.time[-1] - read.data.time[0])
                done.append(_Done(str(path), role, result, duration, tuple(notes)))
                kept.append(read)
                progress((k + 1) / len(inputs))
        if references and reference is None:  # only references were monitored
            reference = _teach(done, references, taught_notes)
        events = [e for d in done for e in _tagged(d.result.events, d.name, d.role)]
        for d in done:
            for message in d.warnings:
                warn(err, message)
        for message in taught_notes:
            warn(err, message)
        if save_reference is not None and reference is not None:
            reference.save(save_reference)
        if output is not None:
            write_events(output, events)
        if report_path is not None:
            from cutforce.reporting.monitor_report import (  # only with --report
                MonitoredFile,
                write_monitor_report,
            )

            items = [MonitoredFile(d.name, d.role, r.data.time, r.data.force, r.data.valid,
                                   d.result, d.warnings) for d, r in zip(done, kept, strict=True)]
            write_monitor_report(report_path, items, reference, command=command_line(ctx))
    console.print(monitor_table(done))
    summary = Counter(e.kind for e in events)
    text = ", ".join(f"{n} {kind}" for kind, n in summary.items()) or "no events"
    written_to = [f"written to {escape(str(output))}"] if output else []
    if report_path:
        written_to.append(f"report {escape(str(report_path))}")
    if save_reference and reference is not None:
        parts = f"{reference.parts} good part" + ("s" if reference.parts != 1 else "")
        written_to.append(f"reference ({parts}) saved to"
                          f" {escape(str(save_reference))}")
    console.print(f"{len(events)} events ({text}) " + "; ".join(written_to),
                  highlight=False, soft_wrap=True)  # fmt: skip


def _not_good(path: object, event: MonitorEvent) -> str:
    return (f"{path}: not a good part to teach: {event.kind} alarm at {event.time:.4f} s"
            f" ({event.detail})")


def _teach(done: Sequence[_Done], references: Sequence[Path], notes: list[str]) -> TeachIn:
    """Learn the references (one program: else a ValueError naming the files).

    A reference's chatter alarm is the program's own where the other references rang as
    much at that place of the path (an entry, a step: :mod:`cutforce.monitoring.chatter`,
    "Teach-in"), and it is taught with a warning; one that no other reference shows (or a
    single reference's) refuses the reference. The warnings go to ``notes``.
    """
    from cutforce.monitoring import DEFAULT_CONFIG, TeachIn

    refs = [d for d in done if d.role == "reference"]
    try:
        taught = TeachIn([d.result.part for d in refs], DEFAULT_CONFIG)
        for k, d in enumerate(refs):
            chatter = [e for e in d.result.events if e.kind == "chatter"]
            if not chatter:
                continue
            others = [r.result.part for j, r in enumerate(refs) if j != k]
            judge = TeachIn(others, DEFAULT_CONFIG) if others else None
            for e in chatter:
                if judge is None or not judge.rang_as_much(e):
                    why = "no other good part rang as much there" if others else (
                        "one good part alone cannot show that it is the program's own")
                    raise ValueError(_not_good(d.name, e) + f"; {why}")
            notes.extend(
                f"{d.name}: chatter alarm at {e.time:.4f} s taught as the program's own (the"
                f" other good parts rang as much there): {e.detail}" for e in chatter)
    except ValueError as exc:
        names = ", ".join(map(str, references))
        raise ValueError(f"references {names}: {exc}") from None
    return taught
