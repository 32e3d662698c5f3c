"""Videos and strips of simulated runs: an observer that films a run, MP4 (PyAV) and PNG strip writers.

Where it sits: beside the data path, at the end. A :class:`VideoRecorder` is one of the observers
:func:`~respilot.sim.run.run_task` calls after each control tick; it keeps the state and draws the frames with
:class:`~respilot.sim.render.HandRenderer` when it is closed, so filming does not slow a live loop.
"""

from __future__ import annotations

import fractions
import math
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np

from respilot.errors import ConfigError, UnknownNameError
from respilot.io.atomic import write_atomic
from respilot.sim.gl import _mujoco
from respilot.sim.render import VIEWS, HandRenderer, Image

__all__ = ["MAX_VIDEO_FRAMES", "VideoRecorder", "write_mp4", "write_strip"]

MAX_VIDEO_FRAMES = 900
"""Frames a :class:`VideoRecorder` keeps in memory at most (then it halves its frame rate)."""


def write_strip(
    frames: Sequence[Image],
    path: str | Path,
    *,
    columns: int = 6,
    labels: Sequence[str] | None = None,
    count: int | None = None,
) -> Path:
    """A PNG contact grid of ``count`` evenly chosen frames (default: up to two rows), written atomically.

    Args:
        frames: (H, W, 3) uint8 pictures, all of one size.
        path: the PNG to write (parent folders are created).
        columns: pictures per row.
        labels: one caption per frame (of ``frames``, not of the chosen ones), drawn under its picture.
        count: how many frames to show (all when larger than ``len(frames)``).
    """
    try:
        from PIL import Image as PILImage
        from PIL import ImageDraw, ImageFont
    except ImportError:
        raise ConfigError("writing a PNG strip needs Pillow: pip install 'respilot[viz]'") from None
    if not len(frames):
        raise ConfigError("a strip needs at least one frame")
    if columns < 1:
        raise ConfigError(f"columns must be at least 1, got {columns}")
    if labels is not None and len(labels) != len(frames):
        raise ConfigError(f"{len(labels)} labels for {len(frames)} frames")
    shape = np.asarray(frames[0]).shape
    if len(shape) != 3 or shape[2] != 3 or any(np.asarray(f).shape != shape for f in frames):
        raise ConfigError(f"strip frames must all be (H, W, 3) like the first, {shape}")
    count = min(len(frames), count if count is not None else 2 * columns)
    chosen = np.unique(np.round(np.linspace(0, len(frames) - 1, max(count, 1))).astype(int))
    height, width = shape[:2]
    gap = 6
    caption = 0 if labels is None else max(16, height // 12)
    rows = -(-len(chosen) // columns)
    shown_columns = min(columns, len(chosen))
    sheet = PILImage.new("RGB", (shown_columns * (width + gap) + gap, rows * (height + caption + gap) + gap), "white")
    draw = ImageDraw.Draw(sheet)
    font = _font(ImageFont, max(10, caption - 4)) if labels is not None else None
    for k, index in enumerate(chosen):
        row, column = divmod(k, columns)
        left, top = gap + column * (width + gap), gap + row * (height + caption + gap)
        sheet.paste(PILImage.fromarray(np.ascontiguousarray(frames[index], dtype=np.uint8)), (left, top))
        if labels is not None:
            draw.text((left + width / 2, top + height + caption / 2), labels[index], fill="#333333", font=font, anchor="mm")
    target = Path(path)
    write_atomic(target, lambda file: sheet.save(file, format="PNG"))
    return target


def _font(image_font: Any, size: int) -> Any:
    try:
        return image_font.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has one bitmap size
        return image_font.load_default()


# ------------------------------------------------------------------------------------------- videos
class VideoRecorder:
    """An observer for :func:`~respilot.sim.run.run_task` that films the run from one view.

    Every ``round(control_rate / fps)`` control ticks (the first included) it keeps the state (rendered when
    the recorder is closed, so filming does not slow a live loop); at most
    ``max_frames`` are kept (when a long run would exceed them every second frame is dropped and the
    capture interval doubles, so the video keeps real time at half the frame rate). :meth:`close` writes
    an MP4 (PyAV: H.264 ``libx264`` if the build has it, else MPEG-4 Part 2; yuv420p, even dimensions)
    or, when the path ends in ``.png`` or PyAV is not installed, a PNG strip of evenly chosen frames.
    Either is written atomically (a temporary file beside the target, then a rename).

    Args:
        path: the file to write (``.mp4`` or ``.png``).
        fps: the frames per second to capture (of simulated time).
        view: the view (:data:`VIEWS`).
        width, height: the frames' size [px] (an odd size is cropped by one pixel in an MP4).
        max_frames: frames kept in memory at most.
        shadows: whether the key light casts shadows.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        fps: float = 30.0,
        view: str = "task",
        width: int = 480,
        height: int = 360,
        max_frames: int = MAX_VIDEO_FRAMES,
        shadows: bool = True,
    ) -> None:
        if not (math.isfinite(fps) and fps > 0):
            raise ConfigError(f"fps must be positive, got {fps}")
        if view not in VIEWS:
            raise UnknownNameError("view", view, VIEWS)
        if max_frames < 2:
            raise ConfigError(f"max_frames must be at least 2, got {max_frames}")
        self.path = Path(path)
        self.fps = float(fps)
        self.view = view
        self.width, self.height = int(width), int(height)
        self.max_frames = int(max_frames)
        self.shadows = shadows
        self.frames: list[Image] = []
        self.times_s: list[float] = []
        self.stride: int | None = None
        self.control_rate_hz: float | None = None
        self._tick = 0
        self._renderer: HandRenderer | None = None
        self._model: Any = None
        self._states: list[Any] = []
        self._closed = False

    def __call__(self, simulation: Any, command: Any) -> None:
        """Called after each control tick; renders the tick's state when a frame is due."""
        if self._closed:
            raise ConfigError(f"video recorder for {self.path} is closed")
        if self._renderer is None:
            self.control_rate_hz = float(simulation.params.control_rate_hz)
            self.stride = max(1, round(self.control_rate_hz / self.fps))
            self._model = simulation.model
            self._renderer = HandRenderer(
                simulation.model,
                self.width,
                self.height,
                palm_body=simulation.hand.description.palm_frame,
                shadows=self.shadows,
            )
        assert self.stride is not None
        if self._tick % self.stride == 0:
            # only the state is kept here (cheap: a live loop is not slowed); frames are drawn in close()
            self._states.append(simulation.data.qpos.copy())
            self.times_s.append(float(simulation.data.time))
            if len(self._states) > self.max_frames:
                self._states, self.times_s = self._states[::2], self.times_s[::2]
                self.stride *= 2
        self._tick += 1

    def _draw(self) -> None:
        """Render the kept states (once), then free the renderer."""
        if self._renderer is None or not self._states:
            return
        mujoco = _mujoco()
        model = self._model
        data = mujoco.MjData(model)
        for qpos in self._states:
            data.qpos[:] = qpos
            mujoco.mj_forward(model, data)
            self.frames.append(self._renderer.render(data, self.view))
        self._states = []

    @property
    def frame_rate(self) -> fractions.Fraction:
        """The frames per second of simulated time of the frames kept (the video's frame rate)."""
        if self.stride is None or self.control_rate_hz is None:
            return fractions.Fraction(self.fps).limit_denominator(1000)
        return fractions.Fraction(self.control_rate_hz).limit_denominator(1000) / self.stride

    def close(self) -> Path:
        """Write the video (or strip) and free the renderer; returns the path written.

        With PyAV missing a ``.mp4`` path becomes the same name with ``.png`` (a strip).
        """
        if self._renderer is not None:
            self._draw()
            self._renderer.close()
            self._renderer = None
        self._closed = True
        if not self.frames:
            raise ConfigError(f"video {self.path}: no frames were recorded (was the recorder passed as an observer?)")
        labels = [f"t = {t:.2f} s" for t in self.times_s]
        if self.path.suffix.lower() == ".png":
            return write_strip(self.frames, self.path, labels=labels)
        try:
            import av
        except ImportError:
            return write_strip(self.frames, self.path.with_suffix(".png"), labels=labels)
        write_mp4(self.frames, self.path, self.frame_rate, av_module=av)
        return self.path

    def __enter__(self) -> VideoRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._closed and exc[0] is None:
            self.close()
        elif self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def write_mp4(frames: Sequence[Image], path: str | Path, fps: float | fractions.Fraction, *, av_module: Any = None) -> Path:
    """Encode (H, W, 3) uint8 frames into an MP4 at ``path`` atomically (libx264 if available, else mpeg4; yuv420p)."""
    if av_module is None:
        try:
            import av as av_module
        except ImportError:
            raise ConfigError("writing an MP4 needs PyAV: pip install 'respilot[sim]'") from None
    av: Any = av_module
    if not len(frames):
        raise ConfigError(f"video {path}: no frames")
    height, width = np.asarray(frames[0]).shape[:2]
    height, width = height - height % 2, width - width % 2  # yuv420p halves the chroma planes
    if width < 2 or height < 2:
        raise ConfigError(f"video {path}: frames of {width} x {height} px are too small")
    rate = fractions.Fraction(fps).limit_denominator(1000)
    codec = _video_codec(av)

    def encode(file: IO[bytes]) -> None:
        with av.open(file, mode="w", format="mp4") as container:
            stream = container.add_stream(codec, rate=rate)
            stream.width, stream.height = width, height
            stream.pix_fmt = "yuv420p"
            if codec == "libx264":
                stream.options = {"crf": "20", "preset": "medium"}
            else:
                stream.bit_rate = 4_000_000
            for image in frames:
                frame = av.VideoFrame.from_ndarray(np.ascontiguousarray(np.asarray(image)[:height, :width]), format="rgb24")
                for packet in stream.encode(frame.reformat(format="yuv420p")):
                    container.mux(packet)
            for packet in stream.encode():
                container.mux(packet)

    target = Path(path)
    write_atomic(target, encode)
    return target


def _video_codec(av: Any) -> str:
    for name in ("libx264", "mpeg4"):
        try:
            av.codec.Codec(name, "w")
        except Exception:  # av.codec.codec.UnknownCodecError and friends
            continue
        return name
    raise ConfigError("this PyAV build has neither the libx264 nor the mpeg4 encoder")
