"""The ``cutforce`` command line (click + rich): one module per command, loaded when used.

:data:`COMMANDS` lists every command with the module that holds it and the first line of its
help, so that ``cutforce --help`` lists them without importing any (and ``cutforce estimate``
loads only what estimating needs). Shared helpers are in :mod:`cutforce.cli.common`.

Exit codes: 0 on success, 1 when a command fails (one red ``error: ...`` line on stderr
naming the file and the column or row), 2 on usage errors (click's convention).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from typing import Any

import click

from cutforce._version import __version__

__all__ = ["COMMANDS", "LazyGroup", "main"]

COMMANDS: dict[str, tuple[str, str]] = {
    "demo": ("cutforce.cli.demo:demo_command",
             "Run the paper's study on the virtual stage paper2016 end to end."),
    "estimate": ("cutforce.cli.estimate:estimate",
                 "Estimate the cutting force of each TRACE and write it with its time stamps."),
    "friction": ("cutforce.cli.friction:friction",
                 "Build the friction map from IDLE runs of the cutting trajectory (no cutting)."),
    "identify": ("cutforce.cli.identify:identify",
                 "Identify the stage from a swept-sine SWEEP trace."),
    "inspect": ("cutforce.cli.inspect:inspect_command",
                "Show what a trace FILE holds: its channels, sample periods, ranges and gaps."),
    "live": ("cutforce.cli.live:live_command",
             "Show the estimated force, its spectrum and the monitors' alarms on a live web"
             " page."),
    "monitor": ("cutforce.cli.monitor:monitor_command",
                "Monitor each TRACE for breakage, chipping, chatter, overload, air cut and"
                " wear."),
    "report": ("cutforce.cli.report:report_command",
               "Write one self-contained HTML report (figures embedded) from your files."),
    "simulate": ("cutforce.cli.simulate:simulate",
                 "Simulate a test on a preset stage and write the trace."),
    "study": ("cutforce.cli.study:study",
              "Run an end-to-end study on the virtual stage (paper Figs. 4 and 19, stage"
              " family)."),
}
"""Command name → (``"module:attribute"`` of the click command, first line of its help)."""


class LazyGroup(click.Group):
    """A click group whose commands are imported when they are used.

    Parameters
    ----------
    *args, **kwargs
        Those of :class:`click.Group`.
    lazy_commands : mapping of str to (str, str)
        Name → (``"module:attribute"``, first line of the command's help).
    """

    def __init__(self, *args: Any, lazy_commands: Mapping[str, tuple[str, str]],
                 **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.lazy_commands = dict(lazy_commands)

    def list_commands(self, ctx: click.Context) -> list[str]:
        """Return every command name, sorted (nothing is imported)."""
        return sorted({*super().list_commands(ctx), *self.lazy_commands})

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        """Return the command, importing its module on first use."""
        if cmd_name in self.lazy_commands and cmd_name not in self.commands:
            module, _, attribute = self.lazy_commands[cmd_name][0].partition(":")
            command = getattr(importlib.import_module(module), attribute)
            self.add_command(command, cmd_name)
        return super().get_command(ctx, cmd_name)

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        """List the commands with their help lines, as click does, without importing them."""
        names = self.list_commands(ctx)
        if not names:
            return
        limit = formatter.width - 6 - max(len(name) for name in names)
        rows = []
        for name in names:
            # a stand-in with the command's first help line shortens it as click does
            command = self.commands.get(name) or click.Command(
                name, help=self.lazy_commands[name][1])
            rows.append((name, command.get_short_help_str(limit)))
        with formatter.section("Commands"):
            formatter.write_dl(rows)


@click.group(cls=LazyGroup, lazy_commands=COMMANDS,
             context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="cutforce")
def main() -> None:
    """Sensorless cutting-force estimation for full-closed ball-screw-driven stages."""
