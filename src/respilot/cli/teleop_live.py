"""``respilot teleop`` with a live source (``--source zenoh | manus-ros2 | manus-jsonl``): frames and toggles from
the transport or a glove, on the wall clock for ``--duration`` seconds, into the responsive control loop (or the
simulated hand with ``--sim``); commands out on the transport with ``--publish``; every status change of the source,
the command and (with ``--method resgp_intent``) each finger's pinch intent told on the terminal, on
``respilot/<robot>/status`` and in the MCAP recording."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from respilot.cli.glove_sim import build_live_source
from respilot.cli.teleop import controller_config, live_toggles, report
from respilot.cli.view_options import chain, close_view, open_view, with_view


def run_live(args: argparse.Namespace, hand: Any, method: str, pipeline: Any) -> int:
    """Frames and toggles from Zenoh (``respilot/<robot>/...``), on the wall clock for ``--duration`` seconds."""
    from respilot.cli.network import open_network_session
    from respilot.pipeline import Controller, FanOutSink, LoopRunner, Pipeline, RecordingSink
    from respilot.transport.sinks import ZenohStatusPublisher
    from respilot.transport.sources import ZenohToggleSource
    from respilot.transport.status import StatusMonitor, print_status

    session = open_network_session(args)
    try:
        frames = build_live_source(args, session)
        toggles = live_toggles(args, [ZenohToggleSource(session, args.robot)])
        print(f"listening on {frames.description} for {args.duration:g} s", file=sys.stderr, flush=True)
        status = ZenohStatusPublisher(session, args.robot)
        monitor = StatusMonitor(frames, [print_status(), status.publish], repeat=[status.publish])  # late joiners too
        if args.sim:
            from respilot.cli.teleop_sim import run_sim

            try:
                return run_sim(args, hand, method, pipeline, frames, toggles, duration_s=args.duration, monitor=monitor)
            finally:
                status.close()
        fingers = tuple(f for f in hand.fingertips if f != "thumb")
        sink: Any = RecordingSink(args.out, hand.joint_names, fingers=fingers)
        recorder = None
        if args.mcap is not None:
            from respilot.recording import McapRecorder

            recorder = McapRecorder(args.mcap, hand.joint_names, fingers, side=args.side)
            sink = FanOutSink(sink, recorder)
        controller = Controller(hand, controller_config(args))
        if recorder is not None:
            monitor.listeners.append(recorder.write_status)
        if args.publish:
            from respilot.transport.sinks import ZenohCommandSink, frame_origin_from

            topic = args.joint_state_topic or None
            publisher = ZenohCommandSink(
                session, args.robot, hand.joint_names, joint_state_topic=topic, frame_origin=frame_origin_from(controller, frames)
            )
            sink = FanOutSink(sink, publisher)
            ros = f" and as sensor_msgs/JointState on {publisher.joint_state_key}" if topic else ""
            print(f"publishing commands on {publisher.key_expr}{ros}", file=sys.stderr, flush=True)
        sink = FanOutSink(sink, monitor)  # after the recorder: it stamps at the tick's time
        view = open_view(args, hand)
        runner = LoopRunner(
            controller,
            pipeline,
            frames,
            with_view(sink, view),
            toggles=toggles,
            on_result=chain(recorder, None if view is None else view.on_result, monitor.on_result),  # + pinch intent
            on_frame=chain(None if recorder is None else recorder.write_frame, None if view is None else view.on_frame),
        )
        try:
            stats = runner.run(duration_s=args.duration, realtime=True, responsive=not args.fixed_grid)
        finally:
            for toggle_source in toggles:
                toggle_source.close()
            if not isinstance(pipeline, Pipeline):
                pipeline.close()
            status.close()
            close_view(view)
        print(f"{frames.received} frames received ({frames.malformed} malformed), source {frames.status}")
        report(args, method, stats, 0)
        return 0
    finally:
        session.close()
