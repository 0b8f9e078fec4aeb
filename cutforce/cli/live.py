"""``cutforce live``: the estimated force, its spectrum and the alarms on a web page, live.

Usage::

    cutforce live --machine M --stage S --friction F [--method medob|kalman]
        --spindle-speed RPM --flutes Z [--force-limit N] [--no-monitors]
        [--reference-file REF.json] --source SRC
        [--host H] [--port P]
        [--events E.jsonl] [--archive DIR] [--exit-at-end] [--rate R]
    cutforce live --demo [--port P] [--rate R] [--exit-at-end]

The library behind it is :mod:`cutforce.live` (docs/live.md: sources, the frame layout,
the page's protocol). Errors before serving (a missing file, a busy port, an unreadable
replay, a reference of another spindle speed or flute count) are one ``error: ...`` line and
exit code 1; a reference whose path does not match the stream's is shown on the page's
health panel and as a ``monitor error: ...`` line, and the part is judged without it. Ctrl-C
ends the run cleanly (exit 0) with the archive closed.
"""

from __future__ import annotations

import asyncio
from pathlib import Path

import click

from cutforce.cli.common import (
    MACHINE_HELP,
    TraceProgress,
    fail_on_error,
    load_estimator,
    method_option,
    stderr,
)

__all__ = ["live_command"]

_SOURCE_HELP = ("replay:FILE (any file the readers take, paced in real time), udp://HOST:PORT"
                " (frames as UDP datagrams) or mqtt://HOST:PORT/TOPIC (frames as MQTT"
                " messages; events published to TOPIC/events). The frame: docs/live.md.")


@click.command("live")
@click.option("--machine", "machine_path", type=click.Path(dir_okay=False, path_type=Path),
              help=MACHINE_HELP + " Its scales convert the frames' channels to SI.")
@click.option("--stage", "stage_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Stage file written by cutforce identify.")
@click.option("--friction", "friction_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Friction map written by cutforce friction (same --method).")
@method_option("Observer.")
@click.option("--spindle-speed", type=click.FloatRange(min=0, min_open=True), metavar="RPM",
              help="Spindle speed [min^-1] (tooth-pass harmonics, per-tooth peaks, monitors).")
@click.option("--flutes", type=click.IntRange(min=1), metavar="Z", help="Flutes of the tool.")
@click.option("--force-limit", type=click.FloatRange(min=0, min_open=True), metavar="N",
              help="Overload alarm above this cutting force [N] (default: no overload limit).")
@click.option("--monitors/--no-monitors", default=True, show_default=True,
              help="Run the tool monitors (breakage, chipping, chatter, overload) on the"
              " estimate.")
@click.option("--reference-file", "reference_file",
              type=click.Path(dir_okay=False, path_type=Path), metavar="REF.json",
              help="A reference written by cutforce monitor --save-reference: the stream is"
              " also judged against it (envelopes, air cut). Another spindle speed or flute"
              " count is refused before serving; another path on the page.")
@click.option("--source", "source_text", metavar="SRC", help=_SOURCE_HELP)
@click.option("--host", default="127.0.0.1", show_default=True,
              help="Address the page is served on; 0.0.0.0 serves every network interface.")
@click.option("--port", type=click.IntRange(0, 65535), default=8050, show_default=True,
              help="Port of the page (0: a free one).")
@click.option("--events", "events_path", type=click.Path(dir_okay=False, path_type=Path),
              help="Append every event to this JSON-lines file as it happens.")
@click.option("--archive", "archive_dir", type=click.Path(file_okay=False, path_type=Path),
              help="Write the estimate and the events into a run folder in DIR (Parquet"
              " segments: a crash loses at most the last second).")
@click.option("--exit-at-end", is_flag=True, help="End when a replay ends (else serve on).")
@click.option("--rate", type=click.FloatRange(min=0, min_open=True), default=1.0,
              show_default=True, help="Replay R times faster (R < 1: slower).")
@click.option("--demo", is_flag=True,
              help="Replay a simulated 60 s cut in which a flute breaks half-way (files made in"
              " --demo-dir on first use; the Kalman observer unless --method is given).")
@click.option("--demo-dir", type=click.Path(file_okay=False, path_type=Path),
              default=Path("cutforce-live-demo"), show_default=True,
              help="Folder of the demo's files.")
def live_command(
    machine_path: Path | None,
    stage_path: Path | None,
    friction_path: Path | None,
    method: str,
    spindle_speed: float | None,
    flutes: int | None,
    force_limit: float | None,
    monitors: bool,
    reference_file: Path | None,
    source_text: str | None,
    host: str,
    port: int,
    events_path: Path | None,
    archive_dir: Path | None,
    exit_at_end: bool,
    rate: float,
    demo: bool,
    demo_dir: Path,
) -> None:
    """Show the estimated force, its spectrum and the monitors' alarms on a live web page.

    One process: source, streaming estimator, monitors, the page (open the address it
    prints), the --events file, the --archive and, for an mqtt:// source, the events on
    TOPIC/events. Stream breaks (lost or late frames, a restarted sender) are counted,
    shown and restart the estimate; a browser or a sender may go and come back. Ctrl-C
    ends it.
    """
    from cutforce.live import LiveRun, LiveSettings, parse_source
    from cutforce.live.monitors import monitor_kinds, tool_monitors
    from cutforce.monitoring import DEFAULT_CONFIG, ProcessInfo, TeachIn

    err = stderr()
    if demo:
        from cutforce.live_demo import LIVE_DEMO_METHOD, prepare_live_demo

        given = [name for name, v in (("--machine", machine_path), ("--stage", stage_path),
                                      ("--friction", friction_path), ("--source", source_text))
                 if v is not None]  # fmt: skip
        if given:
            raise click.UsageError(f"--demo makes its own files; drop {', '.join(given)}")
        with fail_on_error(), TraceProgress(err, "live demo: making the files") as progress:
            ctx = click.get_current_context()
            if ctx.get_parameter_source("method") is click.core.ParameterSource.DEFAULT:
                method = LIVE_DEMO_METHOD
            files, made = prepare_live_demo(demo_dir, method=method, progress=lambda what:
                                            TraceProgress(err, f"live demo: {what}"))  # fmt: skip
            progress(1.0)
        click.echo(f"demo files {'written to' if made else 'found in'} {files.folder}:"
                   f" a {files.duration:g} s cut at {files.spindle_speed:g} min^-1 ({method}),"
                   f" {files.flutes} flutes; a flute breaks at {files.breakage_time:.2f} s of"
                   " the replay (watch for the alarm)")
        machine_path, stage_path, friction_path = files.machine, files.stage, files.friction
        source_text = f"replay:{files.cut}"
        spindle_speed = spindle_speed or files.spindle_speed
        flutes = flutes or files.flutes
    missing = [name for name, v in (("--machine", machine_path), ("--stage", stage_path),
                                    ("--spindle-speed", spindle_speed), ("--flutes", flutes),
                                    ("--source", source_text)) if v is None]  # fmt: skip
    if missing:
        raise click.UsageError(f"missing {', '.join(missing)} (or use --demo)")
    if reference_file is not None and not monitors:
        raise click.UsageError("--reference-file needs the monitors (drop --no-monitors)")
    try:
        source = parse_source(source_text)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="'--source'") from None
    with fail_on_error():
        loaded = load_estimator(machine_path, stage_path, friction_path, method, err)
        machine, stage, settings = loaded.machine, loaded.stage, loaded.settings
        fmap = loaded.friction
        run_info = {"machine": str(machine_path), "stage": str(stage_path),
                    "friction": str(friction_path or ""), "method": method,
                    "lag_compensation": settings.lag_compensation,
                    "force_limit": force_limit, "monitors": monitors,
                    "reference": str(reference_file or "")}  # fmt: skip
        process = ProcessInfo(spindle_speed, flutes, force_limit=force_limit)
        reference = None
        if reference_file is not None:
            reference = TeachIn.load(reference_file, DEFAULT_CONFIG)
            try:
                reference.check(process)
            except ValueError as exc:
                raise ValueError(f"{reference_file}: {exc}") from None
        kinds = monitor_kinds(process, reference)
        live = LiveRun(LiveSettings(
            machine=machine, stage=stage, friction=fmap, settings=settings,
            spindle_speed=spindle_speed, flutes=flutes, source=source, host=host, port=port,
            events=events_path, archive=archive_dir, exit_at_end=exit_at_end, rate=rate,
            monitors=tool_monitors(process, reference=reference) if monitors else None,
            kinds=kinds if monitors else (), run_info=run_info,
        ), log=lambda line: click.echo(line))  # fmt: skip
        if live.archive_folder is not None:
            click.echo(f"archive: {live.archive_folder}")
        asyncio.run(live.serve())
