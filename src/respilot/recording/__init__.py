"""Run recordings: the control loop's commands, results, frames and simulated states as ROS 2 messages in MCAP
(:class:`McapRecorder`, beside the robot sink at the end of the data path), read back with :func:`read_recording`
and exported to HDF5 with :func:`export_hdf5`."""

from respilot.recording.export import RecordedMessage, Recording, export_hdf5, read_messages, read_recording
from respilot.recording.mcap_writer import CUSTOM_MSGDEFS, METADATA_NAME, TOPICS, McapRecorder

__all__ = [
    "CUSTOM_MSGDEFS",
    "METADATA_NAME",
    "TOPICS",
    "McapRecorder",
    "RecordedMessage",
    "Recording",
    "export_hdf5",
    "read_messages",
    "read_recording",
]
