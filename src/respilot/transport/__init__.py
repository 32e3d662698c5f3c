"""respilot over the network, on Eclipse Zenoh: frames in, commands out, and ROS 2 JointState for a robot driver.

Where this sits: between the devices and the control loop, and between the control loop and the robot.
A glove publishes frames (:class:`ZenohFramePublisher`); the host's :class:`ZenohFrameSource` and
:class:`ZenohToggleSource` feed :class:`~respilot.pipeline.loop.LoopRunner`; its :class:`ZenohCommandSink`
publishes each command, as respilot's own message and as a ``sensor_msgs/msg/JointState`` that a ROS 2
node on rmw_zenoh reads. Keys: :mod:`respilot.transport.keys`; wire format: :mod:`respilot.transport.messages`
and :mod:`respilot.transport.ros2`; sessions: :mod:`respilot.transport.session`. Needs the ``net`` extra
(eclipse-zenoh, rosbags).
"""

from respilot.transport.keys import JOINT_STATE_TYPE_HASH, command_key, hand_frame_key, joint_state_key, status_key, toggle_key
from respilot.transport.messages import (
    SCHEMA_VERSION,
    CommandMessage,
    HandFrameMessage,
    StatusMessage,
    ToggleMessage,
    decode_message,
    encode_message,
)
from respilot.transport.session import SessionOptions, free_tcp_port, loopback_options, open_session
from respilot.transport.sinks import (
    ZenohCommandSink,
    ZenohFramePublisher,
    ZenohStatusPublisher,
    ZenohTogglePublisher,
    frame_origin_from,
    wait_for_subscribers,
)
from respilot.transport.sources import ZenohFrameSource, ZenohToggleSource

__all__ = [
    "JOINT_STATE_TYPE_HASH",
    "SCHEMA_VERSION",
    "CommandMessage",
    "HandFrameMessage",
    "SessionOptions",
    "StatusMessage",
    "ToggleMessage",
    "ZenohCommandSink",
    "ZenohFramePublisher",
    "ZenohFrameSource",
    "ZenohStatusPublisher",
    "ZenohTogglePublisher",
    "ZenohToggleSource",
    "command_key",
    "decode_message",
    "encode_message",
    "frame_origin_from",
    "free_tcp_port",
    "hand_frame_key",
    "joint_state_key",
    "loopback_options",
    "open_session",
    "status_key",
    "toggle_key",
    "wait_for_subscribers",
]
