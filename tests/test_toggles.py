"""Fingertip-constraint toggles: the sources (scripted, terminal, evdev) and the set R_c."""

from __future__ import annotations

import io
import math
import os
import struct
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from respilot.errors import InvalidInputError, RespilotError, UnknownNameError
from respilot.io.toggles import (
    INPUT_EVENT,
    ConstraintToggles,
    EvdevToggles,
    InputDeviceError,
    ScriptedToggles,
    TerminalToggles,
    ToggleEvent,
    ToggleSource,
    find_pedal_devices,
)

EV_SYN, EV_KEY, EV_MSC = 0, 1, 4
KEY_A, KEY_B, KEY_C, KEY_Z = 30, 48, 46, 44
MSC_SCAN = 4


def input_event(t_s: float, type_: int, code: int, value: int) -> bytes:
    """A real ``struct input_event`` as the kernel writes it (native long timeval)."""
    sec = math.floor(t_s)
    return struct.pack("@llHHi", sec, round((t_s - sec) * 1e6), type_, code, value)


def key_stroke(t_s: float, code: int, *, repeats: int = 0) -> bytes:
    """What a USB keyboard (the pedal) sends for one tap: scan code, press, SYN, autorepeats, release, SYN."""
    data = input_event(t_s, EV_MSC, MSC_SCAN, 0x70004) + input_event(t_s, EV_KEY, code, 1) + input_event(t_s, EV_SYN, 0, 0)
    for i in range(repeats):
        data += input_event(t_s + 0.25 + 0.03 * i, EV_KEY, code, 2) + input_event(t_s + 0.25 + 0.03 * i, EV_SYN, 0, 0)
    return data + input_event(t_s + 0.5, EV_KEY, code, 0) + input_event(t_s + 0.5, EV_SYN, 0, 0)


@pytest.fixture
def fifo(tmp_path: Path) -> Path:
    path = tmp_path / "event5"
    os.mkfifo(path)
    return path


@pytest.fixture
def fifo_pedal(fifo: Path) -> Iterator[tuple[EvdevToggles, Callable[[bytes], None]]]:
    """An EvdevToggles reading a FIFO, and a function writing bytes into it."""
    pedal = EvdevToggles(fifo)  # the non-blocking reader opens first, so the writer's open does not block
    writer = os.open(fifo, os.O_WRONLY)

    def write(data: bytes) -> None:
        os.write(writer, data)

    yield pedal, write
    os.close(writer)
    pedal.close()


def wait_for(poll: Callable[[], list[ToggleEvent]], count: int, timeout_s: float = 10.0) -> list[ToggleEvent]:
    events: list[ToggleEvent] = []
    deadline = time.monotonic() + timeout_s
    while len(events) < count and time.monotonic() < deadline:
        events += poll()
        time.sleep(0.002)
    return events


# -- scripted --------------------------------------------------------------------------------------------


def test_scripted_events_come_out_once_in_order_when_due() -> None:
    source = ScriptedToggles([(0.3, "middle"), ToggleEvent(0.1, "index", "replay"), (0.2, "ring"), (0.3, "index")])
    assert isinstance(source, ToggleSource)
    assert source.poll(0.05) == []
    assert source.poll(0.1) == [ToggleEvent(0.1, "index", "replay")]  # due exactly at its time
    assert source.poll(0.1) == []  # returned once
    assert source.poll(0.25) == [ToggleEvent(0.2, "ring", "scripted")]
    assert source.poll(0.0) == []  # time going backwards returns nothing
    assert source.remaining == 2
    assert [e.finger for e in source.poll(10.0)] == ["middle", "index"]  # ties keep their order
    assert source.poll(math.inf) == [] and source.remaining == 0
    source.close()


def test_scripted_rejects_malformed_events() -> None:
    with pytest.raises(InvalidInputError, match="timestamp_s, finger"):
        ScriptedToggles([(0.1, "index", "extra")])  # type: ignore[list-item]
    with pytest.raises(InvalidInputError, match="non-finite"):
        ScriptedToggles([(math.nan, "index")])


# -- the set R_c -----------------------------------------------------------------------------------------


def test_toggle_semantics_and_history() -> None:
    toggles = ConstraintToggles()
    assert toggles.active == frozenset() and toggles.fingers == ("index", "middle", "ring")
    source = ScriptedToggles([(1.0, "index"), (2.0, "middle"), (3.0, "index"), (4.0, "middle"), (5.0, "ring")])
    assert [e.finger for e in toggles.apply(source.poll(1.0))] == ["index"]
    assert toggles.active == {"index"}  # pressed once: in
    toggles.apply(source.poll(2.0))
    assert toggles.active == {"index", "middle"}  # a second finger, independently
    toggles.apply(source.poll(3.0))
    assert toggles.active == {"middle"}  # pressed again: out, the other finger untouched
    applied = toggles.apply(source.poll(5.0))
    assert [e.timestamp_s for e in applied] == [4.0, 5.0]
    assert toggles.active == {"ring"}
    assert [(e.timestamp_s, e.finger, after) for e, after in toggles.history] == [
        (1.0, "index", {"index"}),
        (2.0, "middle", {"index", "middle"}),
        (3.0, "index", {"middle"}),
        (4.0, "middle", frozenset()),
        (5.0, "ring", {"ring"}),
    ]
    assert toggles.apply([]) == [] and len(toggles.history) == 5


def test_unknown_finger_is_refused_before_anything_is_applied() -> None:
    toggles = ConstraintToggles(initial=["ring"])
    assert toggles.active == {"ring"}
    with pytest.raises(UnknownNameError, match="unknown finger 'pinky'; known: index, middle, ring") as raised:
        toggles.apply([ToggleEvent(0.0, "index", "scripted"), ToggleEvent(0.1, "pinky", "scripted")])
    assert isinstance(raised.value, KeyError) and isinstance(raised.value, RespilotError)
    assert toggles.active == {"ring"} and toggles.history == []
    with pytest.raises(UnknownNameError):
        ConstraintToggles(fingers=("index", "middle"), initial=["ring"])


# -- evdev -----------------------------------------------------------------------------------------------


def test_evdev_counts_presses_only(fifo_pedal: tuple[EvdevToggles, Callable[[bytes], None]]) -> None:
    pedal, write = fifo_pedal
    assert isinstance(pedal, ToggleSource)
    assert pedal.kernel_clock == "realtime"  # a FIFO cannot switch clocks: its stamps are shifted
    assert pedal.poll(math.inf) == []  # nothing written yet: does not block
    wall_minus_monotonic = time.time() - time.monotonic()  # constant but for clock adjustments
    t0 = time.time() - 5.0
    write(key_stroke(t0, KEY_A, repeats=3) + key_stroke(t0 + 1, KEY_Z) + key_stroke(t0 + 2, KEY_C))
    write(input_event(t0 + 3, EV_MSC, MSC_SCAN, KEY_B) + input_event(t0 + 3, EV_SYN, KEY_B, 1))  # not EV_KEY
    events = pedal.poll(time.monotonic())
    assert [e.finger for e in events] == ["index", "ring"]  # no autorepeat, no release, no unknown KEY_Z
    assert {e.source for e in events} == {f"evdev:{pedal.device_path}"}
    assert pedal.poll(math.inf) == []  # each once
    # wall-clock stamps land on the monotonic clock: shifted by the offset between the clocks (microsecond stamps)
    assert events[0].timestamp_s == pytest.approx(t0 - wall_minus_monotonic, abs=0.01)
    assert events[1].timestamp_s - events[0].timestamp_s == pytest.approx(2.0, abs=1e-5)


def test_evdev_holds_events_until_due_and_joins_split_records(
    fifo_pedal: tuple[EvdevToggles, Callable[[bytes], None]],
) -> None:
    pedal, write = fifo_pedal
    record = input_event(time.time() + 100.0, EV_KEY, KEY_B, 1)
    write(record[:10])
    assert pedal.poll(math.inf) == []  # half a record is kept for later
    write(record[10:])
    assert pedal.poll(time.monotonic()) == []  # stamped in the future: not yet
    assert [e.finger for e in pedal.poll(time.monotonic() + 200.0)] == ["middle"]


def test_evdev_custom_key_codes_from_a_recorded_file(tmp_path: Path) -> None:
    capture = tmp_path / "pedal.bin"
    capture.write_bytes(key_stroke(1.0, KEY_A) + key_stroke(2.0, KEY_B) + key_stroke(3.0, 59))  # 59: KEY_F1
    with EvdevToggles(capture, {59: "thumb", KEY_B: "index"}) as pedal:
        assert [e.finger for e in pedal.poll(math.inf)] == ["index", "thumb"]  # KEY_A is not mapped any more
        assert pedal.poll(math.inf) == []
    # struct input_event as the kernel lays it out: 24 bytes on 64-bit Linux, 16 on 32-bit
    assert INPUT_EVENT.size == (24 if struct.calcsize("P") == 8 else 16)
    assert len(key_stroke(1.0, KEY_A)) == 5 * INPUT_EVENT.size


def test_evdev_missing_device_names_the_path(tmp_path: Path) -> None:
    missing = tmp_path / "event99"
    with pytest.raises(InputDeviceError, match="event99.*plugged in") as raised:
        EvdevToggles(missing)
    assert isinstance(raised.value, RespilotError) and isinstance(raised.value, OSError)
    assert str(missing) in str(raised.value)


@pytest.mark.skipif(os.geteuid() == 0, reason="root can open anything")
def test_evdev_permission_denied_suggests_the_input_group(tmp_path: Path) -> None:
    device = tmp_path / "event7"
    device.write_bytes(b"")
    device.chmod(0)
    with pytest.raises(InputDeviceError, match="permission denied.*event7.*'input' group"):
        EvdevToggles(device)


def test_evdev_grab_of_something_that_is_not_a_device_fails_clearly(fifo: Path) -> None:
    with pytest.raises(InputDeviceError, match="cannot grab input device.*event5"):
        EvdevToggles(fifo, grab=True)


def test_find_pedal_devices(tmp_path: Path) -> None:
    for name in (
        "usb-PCsensor_FootSwitch-event-kbd",
        "usb-iKKEGOL_Triple_Pedal-if01-event-kbd",
        "usb-Logitech_USB_Keyboard-event-kbd",
        "usb-PCsensor_FootSwitch-event-mouse",
    ):
        (tmp_path / name).touch()
    assert [p.name for p in find_pedal_devices(tmp_path)] == [
        "usb-PCsensor_FootSwitch-event-kbd",
        "usb-iKKEGOL_Triple_Pedal-if01-event-kbd",
    ]
    assert find_pedal_devices(tmp_path / "absent") == []


# -- terminal --------------------------------------------------------------------------------------------


def test_terminal_maps_keys_and_ignores_others() -> None:
    read_end, write_end = os.pipe()
    with os.fdopen(read_end, "r") as stream:
        keys = TerminalToggles(stream=stream)
        try:
            assert keys.poll(math.inf) == []  # nothing typed: does not block
            os.write(write_end, b"1x2\n3q1")
            events = wait_for(lambda: keys.poll(time.monotonic()), 4)
            assert [e.finger for e in events] == ["index", "middle", "ring", "index"]
            assert {e.source for e in events} == {"terminal"}
            assert all(e.timestamp_s <= time.monotonic() for e in events)
        finally:
            keys.close()
            os.close(write_end)


def test_terminal_custom_keys_and_clock() -> None:
    read_end, write_end = os.pipe()
    with os.fdopen(read_end, "r") as stream, TerminalToggles({"j": "index", "k": "ring"}, stream, clock=lambda: 42.0) as keys:
        os.write(write_end, b"1jk")
        assert wait_for(lambda: keys.poll(math.inf), 2) == [
            ToggleEvent(42.0, "index", "terminal"),
            ToggleEvent(42.0, "ring", "terminal"),
        ]
        assert keys.poll(41.0) == []
    os.close(write_end)
    with pytest.raises(InvalidInputError, match="single characters"):
        TerminalToggles({"F1": "index"}, io.StringIO(""))


def test_terminal_close_stops_the_thread_promptly() -> None:
    read_end, write_end = os.pipe()  # the writer stays open: the reader would wait forever
    with os.fdopen(read_end, "r") as stream:
        keys = TerminalToggles(stream=stream)
        assert keys.running
        keys.close()  # waits at most a second for the reader thread: it must have stopped by then
        assert not keys.running
        os.write(write_end, b"123")  # nothing reads any more
        assert keys.poll(math.inf) == []
        keys.close()  # idempotent
    os.close(write_end)


def test_terminal_stream_without_a_file_descriptor() -> None:
    with TerminalToggles(stream=io.StringIO("3 2")) as keys:
        assert [e.finger for e in wait_for(lambda: keys.poll(math.inf), 2)] == ["ring", "middle"]


def test_terminal_puts_a_tty_in_cbreak_mode_and_restores_it() -> None:
    termios = pytest.importorskip("termios")
    try:
        master, slave = os.openpty()
    except OSError:
        pytest.skip("no pseudo-terminals here")
    with os.fdopen(slave, "r") as stream:
        before = termios.tcgetattr(slave)
        assert before[3] & termios.ICANON
        keys = TerminalToggles(stream=stream)
        try:
            assert not termios.tcgetattr(slave)[3] & (termios.ICANON | termios.ECHO)
            os.write(master, b"2")  # no Enter: cbreak delivers it at once
            assert [e.finger for e in wait_for(lambda: keys.poll(math.inf), 1)] == ["middle"]
        finally:
            keys.close()
        assert termios.tcgetattr(slave) == before
    os.close(master)
