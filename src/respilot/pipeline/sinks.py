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
    """A recorded command stream.

    Attributes:
        t: (T,) [s] each tick's time on the recording's own clock (its first frame's ``t`` plus control time).
        q: (T, n) [rad] the command sent: the filtered target.
        status: (T,) each command's status.
        joint_names: the hand's joint order.
        q_c: (T, n) [rad] the desired configuration the filter moved toward at each tick (NaN before the first).
        constrained: (T, F) which fingers were in R_c at each tick.
        constrained_fingers: (F,) the fingers of ``constrained``'s columns.
    """

    t: NDArray[np.float64]
    q: NDArray[np.float64]
    status: NDArray[np.str_]
    joint_names: tuple[str, ...]
    q_c: NDArray[np.float64]
    constrained: NDArray[np.bool_]
    constrained_fingers: tuple[str, ...]


class RecordingSink:
    """Buffers commands and writes them to ``path`` (.npz) atomically on :meth:`close`.

    Args:
        path: the .npz to write.
        joint_names: the hand's joint order.
        fingers: the constrainable fingers, the columns of ``constrained``.
        time_offset_s: added to each command's control time, so ``t`` is on the recording's clock.
    """

    def __init__(
        self, path: str | Path, joint_names: tuple[str, ...], *, fingers: tuple[str, ...] = (), time_offset_s: float = 0.0
    ) -> None:
        self.path = Path(path)
        self.joint_names = tuple(joint_names)
        self.fingers = tuple(fingers)
        self.time_offset_s = float(time_offset_s)
        self._t: list[float] = []
        self._q: list[NDArray[np.float64]] = []
        self._q_c: list[NDArray[np.float64]] = []
        self._constrained: list[list[bool]] = []
        self._status: list[str] = []
        self._closed = False
        self._nan = np.full(len(self.joint_names), np.nan)

    def write(self, command: Command) -> None:
        _check(command)
        if command.q.shape != (len(self.joint_names),):
            raise InvalidInputError(f"command has shape {command.q.shape}, expected ({len(self.joint_names)},)")
        self._t.append(self.time_offset_s + command.time_s)
        self._q.append(np.array(command.q, dtype=np.float64))
        self._q_c.append(self._nan if command.q_c is None else np.array(command.q_c, dtype=np.float64))
        self._constrained.append([f in command.constrained for f in self.fingers])
        self._status.append(str(command.status))

    def close(self) -> None:
        if self._closed:
            return
        n = len(self.joint_names)
        q = np.stack(self._q) if self._q else np.zeros((0, n))
        q_c = np.stack(self._q_c) if self._q_c else np.zeros((0, n))
        constrained = np.array(self._constrained, dtype=bool).reshape(len(self._t), len(self.fingers))

        def write(file: object) -> None:
            np.savez(
                file,  # type: ignore[arg-type]
                t=np.array(self._t),
                q=q,
                q_c=q_c,
                status=np.array(self._status),
                joint_names=np.array(self.joint_names),
                constrained=constrained,
                constrained_fingers=np.array(self.fingers, dtype=str),
            )

        write_atomic(self.path, write)
        self._closed = True


def load_command_recording(path: str | Path) -> CommandRecording:
    """Read a file written by :class:`RecordingSink`."""
    with np.load(path, allow_pickle=False) as archive:
        return CommandRecording(
            archive["t"],
            archive["q"],
            archive["status"],
            tuple(str(n) for n in archive["joint_names"]),
            archive["q_c"],
            archive["constrained"],
            tuple(str(f) for f in archive["constrained_fingers"]),
        )


class FanOutSink:
    """Writes each command to several sinks (a robot and a recorder); closes them all, even if one fails."""

    def __init__(self, *sinks: CommandSink) -> None:
        self.sinks = sinks

    def write(self, command: Command) -> None:
        for sink in self.sinks:
            sink.write(command)

    def close(self) -> None:
        errors = []
        for sink in self.sinks:
            try:
                sink.close()
            except Exception as error:
                errors.append(error)
        if errors:
            raise errors[0]
