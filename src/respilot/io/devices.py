"""Live toggle sources: single keys in a terminal and a Linux input device (a USB foot pedal).

* :class:`TerminalToggles`: single key presses in a terminal (``1``/``2``/``3``), read by a background
  thread; for development without a pedal.
* :class:`EvdevToggles`: a Linux input device (``/dev/input/eventN``) read directly, e.g. the iKKEGOL
  USB triple pedal, which enumerates as an HID keyboard sending ``a``/``b``/``c`` by default.
  :func:`find_pedal_devices` lists likely candidates.

Both time-stamp events on ``time.monotonic()``'s clock (``live = True``), so ``poll(time.monotonic())``
returns everything that has happened so far. Unix only (``termios``, ``fcntl``, ``select`` on pipes).
"""

from __future__ import annotations

import atexit
import codecs
import errno
import os
import select
import struct
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any, ClassVar

from respilot.errors import InvalidInputError, RespilotError
from respilot.io.toggle_events import ContextManagedSource, ToggleEvent, _take_due

__all__ = ["EvdevToggles", "InputDeviceError", "TerminalToggles", "find_pedal_devices"]

DEFAULT_TERMINAL_KEYS: Mapping[str, str] = {"1": "index", "2": "middle", "3": "ring"}
# The iKKEGOL triple pedal's factory keys: KEY_A, KEY_B, KEY_C (linux/input-event-codes.h).
DEFAULT_PEDAL_KEY_CODES: Mapping[int, str] = {30: "index", 48: "middle", 46: "ring"}

PEDAL_NAME_HINTS: tuple[str, ...] = ("pedal", "foot", "footswitch", "pcsensor", "ikkegol")

# struct input_event from linux/input.h: struct timeval (two native longs), __u16 type, __u16 code,
# __s32 value. 24 bytes on 64-bit Linux, 16 bytes on 32-bit.
INPUT_EVENT = struct.Struct("@llHHi")
EV_KEY = 1
KEY_PRESS, KEY_RELEASE, KEY_AUTOREPEAT = 1, 0, 2
EVIOCGRAB = 0x40044590  # _IOW('E', 0x90, int)
EVIOCSCLOCKID = 0x400445A0  # _IOW('E', 0xa0, int)
_CLOCK_MONOTONIC = 1  # Linux clockid_t; the clock behind time.monotonic()


class InputDeviceError(RespilotError, OSError):
    """An input device (foot pedal) that cannot be opened, grabbed or read; the message names the path."""


class TerminalToggles(ContextManagedSource):
    """Key presses in a terminal, mapped to fingers; unknown keys are ignored.

    A daemon thread reads characters from ``stream`` (default ``sys.stdin``) and stamps each with
    ``clock()`` when it is read. If the stream is a TTY it is put in cbreak mode (keys arrive without
    Enter and are not echoed; Ctrl-C still works) and restored by :meth:`close`, or at interpreter exit
    if ``close`` is never called (not on SIGKILL). The stream itself is not closed. :meth:`poll` never
    blocks. Streams with a file descriptor are watched with ``select`` and :meth:`close` stops the thread
    at once; a stream without one (``io.StringIO``) is read with ``read(1)`` until its end.
    """

    live: ClassVar[bool] = True

    def __init__(
        self,
        keys: Mapping[str, str] | None = None,
        stream: IO[str] | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.keys = dict(DEFAULT_TERMINAL_KEYS if keys is None else keys)
        for key in self.keys:
            if not isinstance(key, str) or len(key) != 1:
                raise InvalidInputError(f"terminal toggle keys must be single characters, got {key!r}")
        self._stream: IO[str] = sys.stdin if stream is None else stream
        self._clock = clock
        self._pending: deque[ToggleEvent] = deque()
        self._lock = threading.Lock()
        self._closed = False
        self._saved_tty: list[Any] | None = None
        try:
            self._fd: int | None = self._stream.fileno()
        except (AttributeError, OSError, ValueError):  # io.UnsupportedOperation is an OSError and ValueError
            self._fd = None
        self._wake_r, self._wake_w = os.pipe() if self._fd is not None else (-1, -1)
        if self._fd is not None and os.isatty(self._fd):
            self._enter_cbreak(self._fd)
        self._thread = threading.Thread(target=self._run, name="respilot-terminal-toggles", daemon=True)
        self._thread.start()

    def _enter_cbreak(self, fd: int) -> None:
        import termios
        import tty

        self._saved_tty = termios.tcgetattr(fd)
        atexit.register(self._restore_tty)
        tty.setcbreak(fd, termios.TCSANOW)

    def _restore_tty(self) -> None:
        if self._saved_tty is None or self._fd is None:
            return
        import termios

        try:
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._saved_tty)
        except (termios.error, OSError):  # the terminal is gone
            pass
        self._saved_tty = None
        atexit.unregister(self._restore_tty)

    def _keys_read(self, text: str) -> None:
        timestamp_s = self._clock()
        events = [ToggleEvent(timestamp_s, self.keys[c], "terminal") for c in text if c in self.keys]
        if events:
            with self._lock:
                self._pending.extend(events)

    def _run(self) -> None:
        if self._fd is None:
            while not self._closed:
                try:
                    text = self._stream.read(1)
                except (OSError, ValueError):  # closed under us
                    return
                if not text:
                    return
                self._keys_read(text)
            return
        encoding = getattr(self._stream, "encoding", None) or "utf-8"
        decoder = codecs.getincrementaldecoder(encoding)(errors="replace")
        while True:
            try:
                ready, _, _ = select.select([self._fd, self._wake_r], [], [])
            except (OSError, ValueError):
                return
            if self._wake_r in ready:
                return
            try:
                data = os.read(self._fd, 1024)
            except BlockingIOError:
                continue
            except OSError:
                return
            if not data:  # end of stream
                return
            self._keys_read(decoder.decode(data))

    @property
    def running(self) -> bool:
        """Whether the reader thread is still reading (False after close or at the end of the stream)."""
        return self._thread.is_alive()

    def poll(self, now_s: float) -> list[ToggleEvent]:
        with self._lock:
            return _take_due(self._pending, now_s)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        if self._fd is not None:
            os.write(self._wake_w, b"x")
            self._thread.join(timeout=1.0)
            os.close(self._wake_r)
            os.close(self._wake_w)
        self._restore_tty()


class EvdevToggles(ContextManagedSource):
    """A Linux input device (``/dev/input/eventN``) read directly: key presses mapped to fingers.

    Only ``EV_KEY`` events with value 1 (press) count; releases (0), autorepeats (2), unmapped key codes
    and other event types (``EV_SYN``, ``EV_MSC``, ...) are ignored. ``key_codes`` maps Linux key codes to
    fingers (default: the iKKEGOL pedal's factory ``KEY_A``/``KEY_B``/``KEY_C``). ``grab=True`` takes the
    device exclusively (``EVIOCGRAB``) so pedal presses do not also type into other windows.

    Timestamps: the device is asked (``EVIOCSCLOCKID``) to stamp events with ``CLOCK_MONOTONIC``, the clock
    of ``time.monotonic()``, and the kernel's stamps are used as they are (``kernel_clock ==
    "monotonic"``). If that fails (old kernel, or a FIFO or file of recorded ``input_event`` s, as in tests),
    the stamps are taken as the kernel default ``CLOCK_REALTIME`` and shifted onto the monotonic clock by the
    wall-minus-monotonic offset measured when they are read (``kernel_clock == "realtime"``).

    Any file of ``struct input_event`` records can be read, e.g. a capture made with
    ``cat /dev/input/event5 > pedal.bin`` (its realtime stamps are then shifted as above).
    """

    live: ClassVar[bool] = True

    def __init__(self, device_path: str | Path, key_codes: Mapping[int, str] | None = None, *, grab: bool = False) -> None:
        self.device_path = Path(device_path)
        self.key_codes = dict(DEFAULT_PEDAL_KEY_CODES if key_codes is None else key_codes)
        self.source = f"evdev:{self.device_path}"
        self._pending: deque[ToggleEvent] = deque()
        self._partial = b""
        self._grabbed = False
        try:
            self._fd: int | None = os.open(self.device_path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
        except FileNotFoundError as exc:
            raise InputDeviceError(
                exc.errno,
                f"no input device {str(self.device_path)!r}; is the pedal plugged in? Candidates are listed by "
                "find_pedal_devices() or `ls /dev/input/by-id/`",
            ) from exc
        except PermissionError as exc:
            raise InputDeviceError(
                exc.errno,
                f"permission denied opening {str(self.device_path)!r}; add your user to the 'input' group "
                "(`sudo usermod -aG input $USER`, then log in again) or install a udev rule for the pedal",
            ) from exc
        except OSError as exc:
            raise InputDeviceError(exc.errno, f"cannot open input device {str(self.device_path)!r}: {exc.strerror}") from exc
        import fcntl

        try:
            fcntl.ioctl(self._fd, EVIOCSCLOCKID, struct.pack("@i", _CLOCK_MONOTONIC))
            self.kernel_clock = "monotonic"
        except OSError:
            self.kernel_clock = "realtime"
        if grab:
            try:
                fcntl.ioctl(self._fd, EVIOCGRAB, 1)
            except OSError as exc:
                os.close(self._fd)
                self._fd = None
                hint = " (another program has grabbed it)" if exc.errno == errno.EBUSY else ""
                raise InputDeviceError(
                    exc.errno, f"cannot grab input device {str(self.device_path)!r}: {exc.strerror}{hint}"
                ) from exc
            self._grabbed = True

    def _read_available(self) -> bytes:
        assert self._fd is not None
        chunks = []
        while True:
            try:
                data = os.read(self._fd, 64 * INPUT_EVENT.size)
            except BlockingIOError:  # nothing more for now
                break
            except OSError as exc:
                if exc.errno == errno.ENODEV:
                    raise InputDeviceError(exc.errno, f"input device {str(self.device_path)!r} was disconnected") from exc
                raise InputDeviceError(exc.errno, f"cannot read input device {str(self.device_path)!r}: {exc.strerror}") from exc
            if not data:  # end of a file, or a FIFO without a writer
                break
            chunks.append(data)
        return b"".join(chunks)

    def poll(self, now_s: float) -> list[ToggleEvent]:
        if self._fd is not None:
            data = self._partial + self._read_available()
            whole = len(data) - len(data) % INPUT_EVENT.size
            self._partial = data[whole:]
            offset_s = 0.0 if self.kernel_clock == "monotonic" else time.time() - time.monotonic()
            for sec, usec, type_, code, value in INPUT_EVENT.iter_unpack(data[:whole]):
                if type_ != EV_KEY or value != KEY_PRESS:
                    continue
                finger = self.key_codes.get(code)
                if finger is not None:
                    self._pending.append(ToggleEvent(sec + usec * 1e-6 - offset_s, finger, self.source))
        return _take_due(self._pending, now_s)

    def close(self) -> None:
        if self._fd is None:
            return
        if self._grabbed:
            import fcntl

            try:
                fcntl.ioctl(self._fd, EVIOCGRAB, 0)
            except OSError:  # unplugged; closing releases the grab anyway
                pass
        os.close(self._fd)
        self._fd = None

    def __del__(self) -> None:
        fd = getattr(self, "_fd", None)
        if fd is not None:
            os.close(fd)


def find_pedal_devices(by_id_dir: str | Path = "/dev/input/by-id") -> list[Path]:
    """Keyboard event devices whose name suggests a foot pedal, e.g.
    ``/dev/input/by-id/usb-PCsensor_FootSwitch-event-kbd``; sorted, empty if there are none."""
    directory = Path(by_id_dir)
    try:
        entries = sorted(directory.glob("*-event-kbd"))
    except OSError:
        return []
    return [entry for entry in entries if any(hint in entry.name.lower() for hint in PEDAL_NAME_HINTS)]
