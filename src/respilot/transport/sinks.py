"""Commands, frames, toggles and status going out over Zenoh.

Where this sits: :class:`ZenohCommandSink` is the control loop's :class:`~respilot.pipeline.sinks.CommandSink`
on the retargeting host: each command goes out as a :class:`~respilot.transport.messages.CommandMessage`
on ``respilot/<robot>/command`` and, when ``joint_state_topic`` is given, as a ROS 2 JointState in CDR on
the key a ROS 2 node on rmw_zenoh reads (with the attachment rmw_zenoh needs). The command names the
frame behind it (``frame_seq``, ``frame_sent_s``, from ``write``'s arguments or the ``frame_origin``
callable), so the frame's sender can time the whole round trip. :class:`ZenohFramePublisher` is the
other end, for gloves, trackers and tests; :class:`ZenohTogglePublisher` and :class:`ZenohStatusPublisher`
send toggle presses and component status. Publishers are ``express`` (sent at once, not batched).
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

from respilot.errors import InvalidInputError
from respilot.frames import HandFrame
from respilot.io.toggle_events import ToggleEvent
from respilot.pipeline.controller import Command
from respilot.transport.keys import (
    JOINT_STATE_TYPE,
    JOINT_STATE_TYPE_HASH,
    command_key,
    hand_frame_key,
    joint_state_key,
    status_key,
    toggle_key,
)
from respilot.transport.messages import StatusMessage, command_message, encode_message, hand_frame_message, toggle_message
from respilot.transport.ros2 import GID_SIZE, encode_joint_state, rmw_attachment
from respilot.transport.ros2_graph import Ros2GraphPresence

__all__ = [
    "ZenohCommandSink",
    "ZenohFramePublisher",
    "ZenohStatusPublisher",
    "ZenohTogglePublisher",
    "frame_origin_from",
    "wait_for_subscribers",
]

FrameOrigin = Callable[[Command], "tuple[int, float] | None"]
"""Given a command, the ``(seq, t_sent_s)`` of the frame behind it, or None when unknown."""


def _publisher(session: Any, key_expr: str, *, block: bool) -> Any:
    import zenoh

    congestion = zenoh.CongestionControl.BLOCK if block else zenoh.CongestionControl.DROP
    return session.declare_publisher(key_expr, congestion_control=congestion, express=True)


def wait_for_subscribers(publisher: Any, timeout_s: float) -> bool:
    """Wait up to ``timeout_s`` until some subscriber matches ``publisher``'s key; whether one did."""
    deadline = time.monotonic() + timeout_s
    while not publisher.matching_status.matching:
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.005)
    return True


class _Publishing:
    _publishers: tuple[Any, ...] = ()

    def close(self) -> None:
        """Undeclare the publishers (the session stays open); idempotent."""
        for publisher in self._publishers:
            publisher.undeclare()
        self._publishers = ()

    def __enter__(self) -> Any:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ZenohCommandSink(_Publishing):
    """Publishes commands on ``respilot/<robot>/command`` and, optionally, as a ROS 2 JointState.

    Args:
        session: an open ``zenoh.Session`` (not closed here).
        robot: the robot name in the key.
        joint_names: the hand's joint order (the commands' ``q``).
        joint_state_topic: a ROS 2 topic (``/joint_commands``) to publish JointState on too, or None.
        domain_id, type_hash: of the ROS 2 key (:func:`respilot.transport.keys.joint_state_key`).
        stamp_offset_s: added to the command time for the JointState stamp.
        frame_origin: the frame behind a command when ``write`` is not told.
        block: block the publisher when congested instead of dropping (tests that count every command).
        announce: with ``joint_state_topic``, declare node ``/respilot`` and its publisher to the ROS 2 graph
            (rmw_zenoh liveliness tokens, :mod:`respilot.transport.ros2_graph`), so ``ros2 topic list`` shows it.
    """

    def __init__(
        self,
        session: Any,
        robot: str,
        joint_names: tuple[str, ...] | list[str],
        *,
        joint_state_topic: str | None = None,
        domain_id: int = 0,
        type_hash: str = JOINT_STATE_TYPE_HASH,
        stamp_offset_s: float = 0.0,
        frame_origin: FrameOrigin | None = None,
        block: bool = False,
        announce: bool = True,
    ) -> None:
        self.joint_names = tuple(joint_names)
        self.key_expr = command_key(robot)
        self.joint_state_key = (
            None if joint_state_topic is None else joint_state_key(joint_state_topic, domain_id=domain_id, type_hash=type_hash)
        )
        self.stamp_offset_s = float(stamp_offset_s)
        self.frame_origin = frame_origin
        self.sent = 0
        self.gid = os.urandom(GID_SIZE)
        self.publisher = _publisher(session, self.key_expr, block=block)
        self.joint_state_publisher = (
            None if self.joint_state_key is None else _publisher(session, self.joint_state_key, block=block)
        )
        self._publishers = tuple(p for p in (self.publisher, self.joint_state_publisher) if p is not None)
        self.graph: Ros2GraphPresence | None = None
        if joint_state_topic is not None and announce:
            self.graph = Ros2GraphPresence(session, domain_id=domain_id)
            self.graph.add_publisher(joint_state_topic, JOINT_STATE_TYPE, type_hash)

    def close(self) -> None:
        """Undeclare the publishers and the ROS 2 graph tokens (the session stays open); idempotent."""
        super().close()
        if self.graph is not None:
            self.graph.close()

    def write(self, command: Command, *, frame_seq: int | None = None, frame_sent_s: float | None = None) -> None:
        """Publish ``command``; ``frame_seq``/``frame_sent_s`` name its frame (else ``frame_origin`` is asked)."""
        if not self._publishers:
            raise InvalidInputError("this command sink is closed")
        if frame_seq is None and self.frame_origin is not None:
            origin = self.frame_origin(command)
            if origin is not None:
                frame_seq, frame_sent_s = origin
        message = command_message(
            command,
            self.joint_names,
            seq=self.sent,
            frame_seq=-1 if frame_seq is None else frame_seq,
            frame_sent_s=math.nan if frame_sent_s is None else frame_sent_s,
        )
        payload = encode_message(message)
        cdr = (
            None
            if self.joint_state_publisher is None
            else encode_joint_state(command, self.joint_names, stamp_offset_s=self.stamp_offset_s)
        )
        self.publisher.put(payload)
        if cdr is not None and self.joint_state_publisher is not None:
            attachment = rmw_attachment(self.sent + 1, time.time_ns(), self.gid)  # rmw sequence numbers start at 1
            self.joint_state_publisher.put(cdr, attachment=attachment)
        self.sent += 1


def frame_origin_from(controller: Any, source: Any) -> FrameOrigin:
    """A ``frame_origin`` that finds the frame behind the controller's latest result in a :class:`ZenohFrameSource`."""

    def origin(command: Command) -> tuple[int, float] | None:
        latest = controller.latest
        received = None if latest is None else source.origin_of(latest.frame_timestamp_s)
        return None if received is None else (received.seq, received.t_sent_s)

    return origin


class ZenohFramePublisher(_Publishing):
    """Publishes hand frames on ``respilot/<robot>/hand_frame`` (a glove, a tracker, a replay, a test).

    Each frame gets the next ``seq`` and ``t_sent_s = time.time()`` at the moment it is sent.
    """

    def __init__(
        self, session: Any, robot: str, *, side: str = "right", block: bool = False, key_expr: str | None = None
    ) -> None:
        if side not in ("right", "left"):
            raise InvalidInputError(f"side must be 'right' or 'left', got {side!r}")
        self.key_expr = key_expr if key_expr is not None else hand_frame_key(robot)
        self.side = side
        self.sent = 0
        self.publisher = _publisher(session, self.key_expr, block=block)
        self._publishers = (self.publisher,)

    def publish(self, frame: HandFrame) -> tuple[int, float]:
        """Send ``frame``; returns its ``(seq, t_sent_s)``."""
        if not self._publishers:
            raise InvalidInputError("this frame publisher is closed")
        seq, t_sent_s = self.sent, time.time()
        self.publisher.put(encode_message(hand_frame_message(frame, seq=seq, t_sent_s=t_sent_s, side=self.side)))
        self.sent += 1
        return seq, t_sent_s


class ZenohTogglePublisher(_Publishing):
    """Publishes toggle presses on ``respilot/<robot>/toggle`` (a pedal box on another machine)."""

    def __init__(self, session: Any, robot: str) -> None:
        self.key_expr = toggle_key(robot)
        self.publisher = _publisher(session, self.key_expr, block=True)  # a press must not be dropped
        self._publishers = (self.publisher,)

    def publish(self, event: ToggleEvent) -> None:
        self.publisher.put(encode_message(toggle_message(event)))


class ZenohStatusPublisher(_Publishing):
    """Publishes component status on ``respilot/<robot>/status`` (``t_s`` is ``time.time()``)."""

    def __init__(self, session: Any, robot: str) -> None:
        self.key_expr = status_key(robot)
        self.publisher = _publisher(session, self.key_expr, block=False)
        self._publishers = (self.publisher,)

    def publish(self, component: str, status: str, message: str = "") -> None:
        self.publisher.put(encode_message(StatusMessage(t_s=time.time(), component=component, status=status, message=message)))
