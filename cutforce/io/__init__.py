"""Trace files: Parquet and CSV readers and writers (atomic writes); CNC export readers.

Batch reads (:func:`read_any`, :func:`read_file`), streamed reads in constant memory
(:func:`open_trace`), and a description of any file without a machine file
(:func:`describe_file`).
"""

from cutforce.io.assemble import RESAMPLE_METHODS, TraceStream
from cutforce.io.describe import (
    Bandwidth,
    ChannelDescription,
    FileDescription,
    describe_file,
    force_bandwidth,
)
from cutforce.io.formats import ChannelInfo, detect_format
from cutforce.io.mapping import ReadResult, SignalMapping, load_signal_mapping
from cutforce.io.readers import open_trace, read_any, read_file
from cutforce.io.traces import (
    METADATA_KEY,
    load_trace,
    read_trace,
    read_trace_csv,
    save_trace,
    write_trace,
    write_trace_csv,
)
from cutforce.io.validate import TraceFormatError

__all__ = [
    "METADATA_KEY",
    "RESAMPLE_METHODS",
    "Bandwidth",
    "ChannelDescription",
    "ChannelInfo",
    "FileDescription",
    "ReadResult",
    "SignalMapping",
    "TraceFormatError",
    "TraceStream",
    "describe_file",
    "detect_format",
    "force_bandwidth",
    "load_signal_mapping",
    "load_trace",
    "open_trace",
    "read_any",
    "read_file",
    "read_trace",
    "read_trace_csv",
    "save_trace",
    "write_trace",
    "write_trace_csv",
]
