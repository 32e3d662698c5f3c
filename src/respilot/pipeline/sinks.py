"""Where commands go: an in-memory sink (tests) and a recording sink (a .npz written atomically).

Hardware and simulation sinks come later; every sink takes :class:`~respilot.pipeline.controller.Command`
values and refuses anything non-finite, so a bug upstream cannot reach a robot through a sink.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.io.atomic import write_atomic
from respilot.pipeline.controller import Command


class CommandSink(Protocol):
    def write(self, command: Command) -> None: ...
    def close(self) -> None: ...


def _check(command: Command) -> None:
    if not np.isfinite(command.q).all():
        raise InvalidInputError(f"refusing a non-finite command at t={command.time_s}")


class InMemorySink:
    """Keeps every command in a list (``commands``)."""

    def __init__(self) -> None:
        self.commands: list[Command] = []

    def write(self, command: Command) -> None:
        _check(command)
        self.commands.append(command)

    def close(self) -> None:
        pass


class CommandRecording(NamedTuple):
    """A recorded command stream: ``t`` (T,) [s], ``q`` (T, n) [rad], ``status`` (T,), ``joint_names``."""

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    status: NDArray[np.str_]
    joint_names: tuple[str, ...]


class RecordingSink:
    """Buffers commands and writes them to ``path`` (.npz) atomically on :meth:`close`."""

    def __init__(self, path: str | Path, joint_names: tuple[str, ...]) -> None:
        self.path = Path(path)
        self.joint_names = tuple(joint_names)
        self._t: list[float] = []
        self._q: list[NDArray[np.float64]] = []
        self._status: list[str] = []
        self._closed = False

    def write(self, command: Command) -> None:
        _check(command)
        if command.q.shape != (len(self.joint_names),):
            raise InvalidInputError(f"command has shape {command.q.shape}, expected ({len(self.joint_names)},)")
        self._t.append(command.time_s)
        self._q.append(np.array(command.q, dtype=np.float64))
        self._status.append(str(command.status))

    def close(self) -> None:
        if self._closed:
            return
        q = np.stack(self._q) if self._q else np.zeros((0, len(self.joint_names)))

        def write(file: object) -> None:
            np.savez(file, t=np.array(self._t), q=q, status=np.array(self._status), joint_names=np.array(self.joint_names))  # type: ignore[arg-type]

        write_atomic(self.path, write)
        self._closed = True


def load_command_recording(path: str | Path) -> CommandRecording:
    """Read a file written by :class:`RecordingSink`."""
    with np.load(path, allow_pickle=False) as archive:
        return CommandRecording(archive["t"], archive["q"], archive["status"], tuple(str(n) for n in archive["joint_names"]))
