"""Reading ahead: a stream's next chunks read in a background thread while the caller works.

pyarrow parses, converts and writes without holding the GIL, so a reader thread overlaps the
parsing of the next chunk with the work on the current one (estimating, writing). The order
of the chunks and the point where an error surfaces are the same as without it.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterable, Iterator
from typing import TypeVar

__all__ = ["read_ahead"]

T = TypeVar("T")

_ITEM, _END, _ERROR = 0, 1, 2
_POLL = 0.1  # s between checks that the consumer still listens


def read_ahead(items: Iterable[T], depth: int = 2) -> Iterator[T]:
    """Yield the items of ``items``, produced up to ``depth`` ahead in a background thread.

    Parameters
    ----------
    items : iterable
        A stream of chunks (e.g. :class:`~cutforce.io.TraceStream`); iterated in the thread
        only.
    depth : int
        Items held ready at most (memory holds about ``depth + 2`` chunks).

    Yields
    ------
    The items, in order. An exception raised while producing an item is raised here, after
    the items before it. When the caller stops early (an error, ``close()``), the thread
    stops at its next item.
    """
    if depth < 1:
        raise ValueError(f"depth must be >= 1, got {depth}")
    ready: queue.Queue[tuple[int, object]] = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(kind: int, value: object) -> bool:
        while not stop.is_set():
            try:
                ready.put((kind, value), timeout=_POLL)
                return True
            except queue.Full:
                continue
        return False

    def produce() -> None:
        try:
            for item in items:
                if not put(_ITEM, item):
                    return
        except BaseException as exc:  # handed to the consumer, raised there
            put(_ERROR, exc)
            return
        put(_END, None)

    thread = threading.Thread(target=produce, name="cutforce-read-ahead", daemon=True)
    thread.start()
    try:
        while True:
            kind, value = ready.get()
            if kind == _ITEM:
                yield value  # type: ignore[misc]
            elif kind == _END:
                return
            else:
                assert isinstance(value, BaseException)
                raise value
    finally:
        stop.set()
        thread.join()
