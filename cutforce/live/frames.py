r"""The live frame: how a real-time task sends the three servo signals, and how they are joined.

A frame is one little-endian binary message (a UDP datagram or an MQTT payload), 32 bytes of
header and then the three channels, each as ``n`` int32 or float32 values (docs/live.md has
the table, a C struct and a sender)::

    offset  type      field
         0  char[4]   magic b"CFLV"
         4  uint16    version (1)
         6  uint16    channel types: bit k set = channel k is int32, else float32
                      (k = 0 current, 1 motor_angle, 2 table_position)
         8  uint64    sequence number (+1 per frame; the sender's frame counter)
        16  float64   time of the first sample [s, the sender's clock]
        24  uint32    sample period [ns]
        28  uint32    sample count n
        32  n × 4     current            (drive units)
    32 + 4n n × 4     motor_angle        (drive units)
    32 + 8n n × 4     table_position     (drive units)

The values are converted to SI by the machine file's ``[signals]`` ``scale`` and ``offset``
of ``current``, ``motor_angle`` and ``table_position`` (their ``column`` is not used); an
unmapped channel is taken as SI already. int32 channels are encoder counters: they may wrap
at ±2³¹ and are unwrapped across frames.

:class:`FrameJoiner` turns the frames of one sender into :class:`Block`\\ s of a continuous
stream. A frame is joined to the previous one only if its sequence number is the next one
and its first sample follows the previous frame's last by one sample period; otherwise the
stream's continuity is broken *explicitly*: the block says ``restart`` and why (frames lost,
a time gap, a restarted sender), and the counters say how many frames were lost, came late
(dropped, never joined) or were malformed.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from cutforce.io.mapping import ColumnMap, SignalMapping
from cutforce.trace import Trace, TraceMeta

__all__ = [
    "CHANNELS",
    "HEADER",
    "MAGIC",
    "MAX_SAMPLES_UDP",
    "REORDER_WINDOW",
    "RESTART_SILENCE",
    "VERSION",
    "Block",
    "Frame",
    "FrameError",
    "FrameJoiner",
    "StreamCounters",
    "decode_frame",
    "encode_frame",
]

MAGIC = b"CFLV"
VERSION = 1
HEADER = struct.Struct("<4sHHQdII")
"""The 32-byte header: magic, version, channel types, sequence, first time, period [ns], n."""
CHANNELS: tuple[str, ...] = ("current", "motor_angle", "table_position")
MAX_SAMPLES_UDP = (65507 - HEADER.size) // 12
"""Most samples one UDP datagram can carry (5456)."""
REORDER_WINDOW = 64
"""A frame up to this many sequence numbers behind the expected one came late (dropped);
further behind, the sender has restarted."""
RESTART_SILENCE = 0.5
"""[s] A frame behind the expected one after this long without frames: the sender restarted."""


class FrameError(ValueError):
    """A message that is not a valid frame (the text says what was expected and what came)."""


@dataclass(frozen=True)
class Frame:
    """One decoded frame (values still in the drive's units).

    Parameters
    ----------
    sequence : int
        The sender's frame counter.
    time : float
        Time of the first sample [s, sender's clock].
    sample_period : float
        [s].
    channels : tuple of ndarray
        ``current``, ``motor_angle``, ``table_position``, shape (n,) each; int32 or float32
        as sent.
    """

    sequence: int
    time: float
    sample_period: float
    channels: tuple[np.ndarray, np.ndarray, np.ndarray]

    def __len__(self) -> int:
        return int(self.channels[0].shape[0])


def encode_frame(
    sequence: int,
    time: float,
    sample_period: float,
    current: np.ndarray,
    motor_angle: np.ndarray,
    table_position: np.ndarray,
) -> bytes:
    """Pack one frame (see the module docstring for the layout).

    Parameters
    ----------
    sequence : int
        Frame counter, >= 0.
    time : float
        Time of the first sample [s].
    sample_period : float
        [s]; sent in whole nanoseconds.
    current, motor_angle, table_position : ndarray, shape (n,)
        Each int32 (counters) or float32; other integer dtypes are sent as int32, other
        floats as float32.

    Returns
    -------
    bytes
        ``32 + 12 n`` bytes.
    """
    arrays, types = [], 0
    for k, values in enumerate((current, motor_angle, table_position)):
        a = np.asarray(values)
        if np.issubdtype(a.dtype, np.integer):
            types |= 1 << k
            arrays.append(a.astype("<i4"))
        else:
            arrays.append(a.astype("<f4"))
    n = arrays[0].shape[0]
    if any(a.ndim != 1 or a.shape[0] != n for a in arrays):
        raise FrameError(f"channels must be 1-D of equal length, got {[a.shape for a in arrays]}")
    period_ns = round(sample_period * 1e9)
    if not 0 < period_ns < 2**32:
        raise FrameError(f"sample period must lie in (0, 4.29) s, got {sample_period!r}")
    head = HEADER.pack(MAGIC, VERSION, types, int(sequence), float(time), period_ns, n)
    return head + b"".join(a.tobytes() for a in arrays)


def decode_frame(payload: bytes | bytearray | memoryview) -> Frame:
    """Unpack one frame.

    Parameters
    ----------
    payload : bytes-like
        One datagram or MQTT message.

    Returns
    -------
    Frame

    Raises
    ------
    FrameError
        Wrong magic or version, unknown channel-type bits, zero period, or a length that is
        not ``32 + 12 n``.
    """
    size = len(payload)
    if size < HEADER.size:
        raise FrameError(f"frame of {size} bytes is shorter than the {HEADER.size}-byte header")
    magic, version, types, sequence, time, period_ns, n = HEADER.unpack_from(payload)
    if magic != MAGIC:
        raise FrameError(f"frame starts with {magic!r}, expected {MAGIC!r}")
    if version != VERSION:
        raise FrameError(f"frame version {version}, this receiver reads version {VERSION}")
    if types & ~0b111:
        raise FrameError(f"channel-type bits {types:#06b}: only bits 0-2 are defined")
    if period_ns == 0:
        raise FrameError("frame has a sample period of 0 ns")
    if size != HEADER.size + 12 * n:
        raise FrameError(f"frame of {size} bytes with n = {n} samples, expected"
                         f" {HEADER.size + 12 * n} bytes")
    if not math.isfinite(time):
        raise FrameError(f"frame time {time!r} is not finite")
    chans = []
    for k in range(3):
        dtype = "<i4" if types >> k & 1 else "<f4"
        chans.append(np.frombuffer(payload, dtype=dtype, count=n, offset=HEADER.size + 4 * n * k))
    return Frame(int(sequence), float(time), period_ns * 1e-9, (chans[0], chans[1], chans[2]))


@dataclass(frozen=True)
class Block:
    """Samples of one source, in SI units, as the pipeline consumes them.

    Parameters
    ----------
    trace : Trace
        The samples (``time`` on the source's clock).
    entered : float
        Wall-clock time [s since the epoch] at which the block's last sample entered this
        process (a replay: when it was due); sample-to-screen latency is counted from here.
    restart : bool
        The stream's continuity is broken before this block (the first block, lost frames,
        a time gap, a restarted sender): the estimator starts over.
    reason : str
        Why, for the marker on the page and in the archive ("" when continuous).
    """

    trace: Trace
    entered: float
    restart: bool = False
    reason: str = ""

    def __len__(self) -> int:
        return len(self.trace)


@dataclass
class StreamCounters:
    """What a frame source has seen (shown on the page as the stream's health).

    Attributes
    ----------
    frames : int
        Frames joined into the stream.
    samples : int
        Samples in them.
    lost : int
        Frames skipped by the sequence numbers (never received in their turn).
    late : int
        Frames that came after a later one, or twice (dropped, never joined).
    malformed : int
        Messages that were not frames.
    restarts : int
        Continuity breaks (lost frames, time gaps, sender restarts), not counting the start.
    last_error : str
        The last malformed message's reason.
    """

    frames: int = 0
    samples: int = 0
    lost: int = 0
    late: int = 0
    malformed: int = 0
    restarts: int = 0
    last_error: str = ""

    def to_dict(self) -> dict[str, int | str]:
        """Return the counters as a dictionary."""
        return {"frames": self.frames, "samples": self.samples, "lost": self.lost,
                "late": self.late, "malformed": self.malformed, "restarts": self.restarts,
                "last_error": self.last_error}  # fmt: skip


@dataclass
class _Channel:
    convert: ColumnMap | None
    last_raw: int | None = None  # last int32 value (unwrapping)
    unwrapped: int = 0  # its unwrapped value


@dataclass
class FrameJoiner:
    """Join the frames of one sender into a stream of :class:`Block` (module docstring).

    Parameters
    ----------
    mapping : SignalMapping
        The machine file's ``[signals]``: scale and offset of the three channels, and the
        sample period the frames must have (when given).
    source : str
        Name of the source, for the blocks' ``meta.source``.
    """

    mapping: SignalMapping = field(default_factory=SignalMapping)
    source: str = ""
    counters: StreamCounters = field(default_factory=StreamCounters)

    def __post_init__(self) -> None:
        self._channels = [_Channel(getattr(self.mapping, name)) for name in CHANNELS]
        self._next_sequence: int | None = None
        self._next_time = math.nan
        self._period: float | None = None
        self._last_entered = -math.inf

    def push(self, payload: bytes | bytearray | memoryview, entered: float) -> Block | None:
        """Take one message; return its block, or None if it is dropped.

        Parameters
        ----------
        payload : bytes-like
            The message.
        entered : float
            When it arrived [s since the epoch].

        Returns
        -------
        Block or None
            None for a malformed or late frame (counted in :attr:`counters`).
        """
        try:
            frame = decode_frame(payload)
            self._check_period(frame)
        except FrameError as exc:
            self.counters.malformed += 1
            self.counters.last_error = str(exc)
            return None
        if len(frame) == 0:
            return None
        reason = self._continuity(frame, entered)
        if reason is None:
            return None
        period = frame.sample_period
        values = [self._to_si(ch, raw, restart=reason != "") for ch, raw in
                  zip(self._channels, frame.channels, strict=True)]  # fmt: skip
        n = len(frame)
        time = frame.time + period * np.arange(n)
        meta = TraceMeta(sample_period=period, source=self.source)
        trace = Trace(time, values[0], values[1], values[2], meta)
        self._next_sequence = frame.sequence + 1
        self._next_time = frame.time + n * period
        self._period = period
        self._last_entered = entered
        self.counters.frames += 1
        self.counters.samples += n
        first = self.counters.frames == 1
        if reason and not first:
            self.counters.restarts += 1
        return Block(trace, entered, restart=first or reason != "",
                     reason="start" if first else reason)  # fmt: skip

    def _check_period(self, frame: Frame) -> None:
        expected = self.mapping.sample_period
        if expected is not None and not math.isclose(frame.sample_period, expected,
                                                     rel_tol=1e-6, abs_tol=1e-9):  # fmt: skip
            raise FrameError(f"frame sample period {frame.sample_period:g} s, the machine file"
                             f" says {expected:g} s")

    def _continuity(self, frame: Frame, entered: float) -> str | None:
        """Return "" if the frame continues the stream, the reason of a break, None: drop."""
        expected = self._next_sequence
        if expected is None:
            return "start"
        period = frame.sample_period
        behind = expected - frame.sequence
        silent = entered - self._last_entered > RESTART_SILENCE
        if (0 < behind <= REORDER_WINDOW and not silent
                and frame.time < self._next_time - 0.5 * period):
            self.counters.late += 1
            return None
        back = frame.time < self._next_time - 0.5 * period
        if behind > 0 or (frame.sequence == expected and back):
            return f"sender restarted (frame {frame.sequence} after {expected - 1})"
        if frame.sequence > expected:
            self.counters.lost += frame.sequence - expected
            return f"{frame.sequence - expected} frame(s) lost"
        if self._period is not None and not math.isclose(period, self._period, rel_tol=1e-9):
            return f"sample period changed to {period:g} s"
        jump = frame.time - self._next_time
        if abs(jump) > 0.5 * period:
            return f"time gap of {jump:.6g} s"
        return ""

    def _to_si(self, ch: _Channel, raw: np.ndarray, *, restart: bool) -> np.ndarray:
        if raw.dtype.kind == "i":
            wide = raw.astype(np.int64)
            # counters wrap at ±2**31: unwrap the steps, carried across frames
            first = int(wide[0])
            if ch.last_raw is None or restart:
                start = first
            else:
                start = ch.unwrapped + _wrap(first - ch.last_raw)
            steps = np.diff(wide)
            steps = (steps + 2**31) % 2**32 - 2**31
            values = np.empty(wide.shape[0], dtype=np.int64)
            values[0] = start
            np.cumsum(steps, out=values[1:])
            values[1:] += start
            ch.last_raw, ch.unwrapped = int(wide[-1]), int(values[-1])
            out = values
        else:
            out = raw.astype(np.float64)
        return ch.convert.to_si(out) if ch.convert is not None else out.astype(np.float64)


def _wrap(step: int) -> int:
    return (step + 2**31) % 2**32 - 2**31
