"""Camera hand tracking: MediaPipe landmarks from a camera or a video, as hand frames on the transport.

Where this sits: a source of operator data beside the glove. :mod:`respilot.track.landmarker` runs in its
own environment and process (``make track-env``); :mod:`respilot.track.landmarks` converts its landmarks
into :class:`~respilot.frames.HandFrame` values; :mod:`respilot.track.tracker` runs the process and
publishes the frames and their status (``respilot track``).
"""
