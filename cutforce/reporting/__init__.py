"""Reports: figures (matplotlib, Agg) embedded in one self-contained HTML page.

:func:`write_report` takes what the other layers made — a fit
(:class:`~cutforce.identification.FitResult`), a stage file, friction maps, scored cuts
(:func:`cutforce.estimation.compare_cut`), an error-over-speed result — and writes one page
with the sections whose data is given. :mod:`.figures` draws, :mod:`.html` holds the page's
building blocks, :mod:`.contents` picks what to show, :mod:`.report` assembles the page.
"""

from cutforce.reporting.contents import display_maps, sweep_from
from cutforce.reporting.report import INFORMATION_BARRIER, Provenance, render_report, write_report

__all__ = [
    "INFORMATION_BARRIER",
    "Provenance",
    "display_maps",
    "render_report",
    "sweep_from",
    "write_report",
]
