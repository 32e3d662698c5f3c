"""Reading run recordings back (complete or cut short by a crash) and exporting them as HDF5.

This sits after the run, at the end of the data path: :class:`~respilot.recording.mcap_writer.McapRecorder` wrote
the .mcap; :func:`read_messages` decodes it with the message definitions embedded in the file (no respilot type
is needed), reading a file without a summary, cut short by a crash, up to its last complete record;
:func:`export_hdf5` turns every topic into arrays for analysis.

HDF5 layout: one group per topic (``/respilot/command`` -> group ``respilot/command``) holding ``log_time_ns``
(UNIX time [ns]), ``t`` [s] (control time: seconds since the recording's origin) and one dataset per message
field, nested messages as sub-groups (``header/stamp/sec``). Numeric arrays of one length stack to (T, L) (ragged
ones are padded with NaN, booleans with False), strings are UTF-8 strings; a ``string[]`` field that never
changes (JointState ``name``) is stored once, as (L,). The file's attributes: ``joint_names``, ``fingers``,
``side``, ``origin_ns``, ``respilot_version`` (of the recording), ``exported_by_respilot_version``, ``source``
and ``truncated`` (the recording ended without its summary).
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import IO, Any, NamedTuple

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from respilot import __version__
from respilot.errors import InvalidInputError
from respilot.io.atomic import _umask

_MCAP_MAGIC = b"\x89MCAP0\r\n"

__all__ = ["RecordedMessage", "Recording", "export_hdf5", "read_messages", "read_recording"]


class RecordedMessage(NamedTuple):
    """One decoded message: its topic, type, log time [ns] and the message (a rosbags dataclass)."""

    topic: str
    msgtype: str
    log_time_ns: int
    msg: Any


@dataclass
class Recording:
    """A whole recording: messages in file order, the ``respilot`` metadata, and whether the file was cut short."""

    messages: list[RecordedMessage] = field(default_factory=list)
    metadata: dict[str, str] = field(default_factory=dict)
    truncated: bool = False


def _records(stream: IO[bytes], state: Recording) -> Iterator[object]:
    """The file's records up to the first incomplete one (a crash's cut); sets ``state.truncated``."""
    if stream.read(len(_MCAP_MAGIC)) != _MCAP_MAGIC:
        raise InvalidInputError(f"{getattr(stream, 'name', 'stream')}: not an MCAP file")
    records = StreamReader(stream, skip_magic=True).records
    while True:
        try:
            record = next(records)
        except StopIteration:
            return
        except (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError):  # a record cut off mid-way
            state.truncated = True
            return
        yield record


def read_recording(path: str | Path) -> Recording:
    """Decode every message of a recording (complete, or cut short by a crash: read up to its last whole record)."""
    store = get_typestore(Stores.EMPTY)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    state = Recording()
    with open(path, "rb") as stream:
        for record in _records(stream, state):
            if isinstance(record, Schema):
                schemas[record.id] = record
                if record.encoding != "ros2msg":
                    raise InvalidInputError(f"{path}: schema {record.name} is {record.encoding!r}, not ros2msg")
                store.register(get_types_from_msg(record.data.decode(), record.name))
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata) and record.name == "respilot":
                state.metadata = dict(record.metadata)
            elif isinstance(record, Message):
                channel = channels[record.channel_id]
                msgtype = schemas[channel.schema_id].name
                msg = store.deserialize_cdr(record.data, msgtype)
                state.messages.append(RecordedMessage(channel.topic, msgtype, record.log_time, msg))
    return state


def read_messages(path: str | Path) -> list[RecordedMessage]:
    """The decoded messages of a recording, in file order (see :func:`read_recording`)."""
    return read_recording(path).messages


def _flatten(msg: Any, prefix: str, out: dict[str, list[Any]]) -> None:
    for item in fields(msg):
        value = getattr(msg, item.name)
        key = f"{prefix}{item.name}"
        if is_dataclass(value):
            _flatten(value, key + "/", out)
        else:
            out.setdefault(key, []).append(value)


def _stack(values: list[Any]) -> tuple[np.ndarray, bool]:
    """Values of one field across messages as one array; True when the field is a constant list of strings."""
    first = values[0]
    if isinstance(first, str):
        return np.array(values, dtype=object), False
    if isinstance(first, list):  # string[]
        if all(v == first for v in values):
            return np.array(first, dtype=object), True
        width = max(len(v) for v in values)
        return np.array([list(v) + [""] * (width - len(v)) for v in values], dtype=object), False
    if isinstance(first, np.ndarray):
        width = max(len(v) for v in values)
        if all(len(v) == width for v in values):
            return np.stack(values), False
        fill: Any = False if first.dtype == np.bool_ else np.nan
        dtype = np.bool_ if first.dtype == np.bool_ else np.float64
        padded: np.ndarray = np.full((len(values), width), fill, dtype=dtype)
        for row, v in zip(padded, values, strict=True):
            row[: len(v)] = v
        return padded, False
    return np.array(values), False


def export_hdf5(mcap_path: str | Path, h5_path: str | Path) -> Path:
    """Write every topic of the recording ``mcap_path`` as datasets in ``h5_path`` (atomically); returns the path.

    Needs h5py (``pip install respilot[export]``).
    """
    import h5py  # an optional dependency (respilot[export]): only the export needs it

    recording = read_recording(mcap_path)
    by_topic: dict[str, list[RecordedMessage]] = {}
    for message in recording.messages:
        by_topic.setdefault(message.topic, []).append(message)
    strings = h5py.string_dtype("utf-8")
    first_ns = recording.messages[0].log_time_ns if recording.messages else 0
    origin_ns = int(recording.metadata.get("origin_ns", first_ns))

    def write(temporary: Path) -> None:
        with h5py.File(temporary, "w") as h5:
            meta = recording.metadata
            h5.attrs["joint_names"] = json.loads(meta.get("joint_names", "[]"))
            h5.attrs["fingers"] = json.loads(meta.get("fingers", "[]"))
            h5.attrs["side"] = meta.get("side", "")
            h5.attrs["origin_ns"] = origin_ns
            h5.attrs["respilot_version"] = meta.get("respilot_version", "")
            h5.attrs["exported_by_respilot_version"] = __version__
            h5.attrs["source"] = str(Path(mcap_path).name)
            h5.attrs["truncated"] = recording.truncated
            for topic, messages in sorted(by_topic.items()):
                group = h5.create_group(topic.strip("/"))
                group.attrs["msgtype"] = messages[0].msgtype
                log_time_ns = np.array([m.log_time_ns for m in messages], dtype=np.int64)
                group.create_dataset("log_time_ns", data=log_time_ns)
                group.create_dataset("t", data=(log_time_ns - origin_ns) * 1e-9)
                columns: dict[str, list[Any]] = {}
                for message in messages:
                    _flatten(message.msg, "", columns)
                for key, values in columns.items():
                    array, constant = _stack(values)
                    if array.dtype == object:
                        dataset = group.create_dataset(key, data=array.astype(str).astype(object), dtype=strings)
                    else:
                        dataset = group.create_dataset(key, data=array)
                    if constant:
                        dataset.attrs["constant"] = True

    h5_path = Path(h5_path)
    h5_path.parent.mkdir(parents=True, exist_ok=True)
    handle, name = tempfile.mkstemp(prefix=f".{h5_path.name}.", suffix=".tmp", dir=h5_path.parent)
    os.close(handle)
    temporary = Path(name)
    try:
        write(temporary)  # h5py writes by name (it reads back what it wrote); then fsync and rename over h5_path
        with open(temporary, "rb+") as file:
            os.fsync(file.fileno())
        os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, h5_path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    return h5_path
