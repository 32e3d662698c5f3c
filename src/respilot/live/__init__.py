"""Live operator sources: frames from a device or a network stream as they arrive.

Where this sits: between an operator device and :class:`~respilot.pipeline.loop.LoopRunner`. Every live
source keeps the newest :class:`~respilot.frames.HandFrame` in a :class:`~respilot.io.live_frames.LiveFrameSource`
(stamped on the receiving host's clock at arrival, with counters and a status), which the loop polls.

- :mod:`respilot.io.live_frames`: the shared newest-frame buffer (status ``waiting``/``live``/``stalled``/``disconnected``).
- :mod:`respilot.live.manus`: a Manus glove sample (ergonomics, raw skeleton) to a frame; per-operator settings.
- :mod:`respilot.live.manus_ros2`: the vendor's ROS 2 glove message over Zenoh (rmw_zenoh keys, CDR).
- :mod:`respilot.live.jsonl`: a JSON-lines glove stream from a file, stdin or a TCP socket.
- :mod:`respilot.live.glove_sim`: a simulated glove that publishes in each of these formats.

Nothing here is imported by ``import respilot.live``; import the module you need (Zenoh and rosbags load
only with the modules that use them).
"""
