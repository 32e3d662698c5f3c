"""``respilot export``: a run recorded as MCAP (``teleop --mcap``) to HDF5 for learning pipelines."""

from __future__ import annotations

import argparse
from pathlib import Path

from respilot.errors import InvalidInputError


def run(args: argparse.Namespace) -> int:
    from respilot.recording import export_hdf5, read_recording

    if not args.recording.is_file():
        raise InvalidInputError(f"{args.recording} does not exist")
    out = args.out if args.out is not None else args.recording.with_suffix(".h5")
    recording = read_recording(args.recording)
    export_hdf5(args.recording, out)
    topics: dict[str, int] = {}
    for message in recording.messages:
        topics[message.topic] = topics.get(message.topic, 0) + 1
    cut = " (the recording was cut off: exported up to its last flushed second)" if recording.truncated else ""
    print(f"wrote {out}: " + ", ".join(f"{topic} {count}" for topic, count in sorted(topics.items())) + cut)
    return 0


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg,unused-ignore]
    export = commands.add_parser(
        "export",
        help="a run recorded as MCAP (teleop --mcap) to HDF5: one group per topic, a dataset per field",
        description="Reads an MCAP run recording (also one cut off by a crash, up to its last flushed second) and "
        "writes every topic as HDF5 datasets (log time, control time t, one dataset per message field), atomically. "
        "Needs respilot[net,export].",
    )
    export.add_argument("recording", type=Path, help="the .mcap file")
    export.add_argument("--out", type=Path, help="the .h5 to write (default: beside the recording)")
    export.set_defaults(run=run)
