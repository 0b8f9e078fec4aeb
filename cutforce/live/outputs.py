"""Event outputs besides the page and the archive: the ``--events`` JSON-lines file.

Each event is appended as one JSON object on its own line (the form
``cutforce.monitoring.read_events`` reads), written with one ``write`` call, flushed and
synced to disk as it happens, so an alarm that was shown is on disk too, and a crash leaves
every earlier line whole. The file is appended to: a restarted command adds its events to
those of the run before.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["JsonLinesSink"]


class JsonLinesSink:
    """Append events to a JSON-lines file.

    Parameters
    ----------
    path : Path
        The file (created if missing; its directory must exist).
    """

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        if not self.path.parent.is_dir():
            raise FileNotFoundError(f"{self.path}: directory {str(self.path.parent)!r}"
                                    " does not exist")  # fmt: skip
        self._fh = open(self.path, "ab")  # noqa: SIM115 - open for the run, closed by close()
        self.written = 0

    def emit(self, event: dict[str, Any]) -> None:
        """Append one event and sync it to disk."""
        line = json.dumps(event, ensure_ascii=False, allow_nan=False) + "\n"
        self._fh.write(line.encode("utf-8"))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self.written += 1

    def close(self) -> None:
        """Close the file."""
        self._fh.close()
