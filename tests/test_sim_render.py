"""Pictures of the simulated hand: named views, configurations, videos and strips, atomic writes."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from respilot.errors import ConfigError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.pipeline.core import Pipeline
from respilot.sim.pictures import finger_geoms, render_configurations
from respilot.sim.render import BACKDROP_RGBA, VIEWS, HandRenderer, rendering_available, rendering_unavailable_reason
from respilot.sim.script import OperatorScript, pose
from respilot.sim.tasks.base import Task, TaskScore, add_box, add_free_body
from respilot.sim.video import VideoRecorder, write_strip

mujoco = pytest.importorskip("mujoco")
pytestmark = pytest.mark.skipif(not rendering_available(), reason=f"no offscreen rendering: {rendering_unavailable_reason()}")

BACKDROP = np.round(255 * np.array(BACKDROP_RGBA[:3])).astype(int)


def hand_pixels(image: np.ndarray) -> np.ndarray:
    """Where the picture is not the backdrop."""
    return np.abs(image.astype(int) - BACKDROP).max(axis=-1) > 3


def scene(hand: RobotHand, mounting: str) -> tuple[Any, Any]:
    from respilot.sim.hand_model import build_hand_spec
    from respilot.sim.hand_model import mounting as get_mounting

    spec = build_hand_spec(hand, mounting)
    mount = get_mounting(mounting)
    if mounting == "palm_up":  # a 5 cm cube on the palm
        body = add_free_body(spec, "cube", mount.to_world(np.array([0.0111 + 0.0251, 0.0, -0.0475])))
        add_box(body, (0.025, 0.025, 0.025), mass_kg=0.05, rgba=(0.85, 0.45, 0.15, 1.0))
    else:  # a card on a table under the palm
        table = spec.worldbody.add_body(name="table", pos=[0.05, 0.0, -0.01])
        add_box(table, (0.25, 0.25, 0.01), rgba=(0.62, 0.5, 0.38, 1.0))
        body = add_free_body(spec, "card", (0.05, 0.0, 0.0005))
        add_box(body, (0.043, 0.027, 0.0004), mass_kg=0.005, rgba=(0.2, 0.45, 0.85, 1.0))
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("mounting", ["palm_up", "palm_down"])
def test_every_view_shows_the_hand_centred_and_the_views_differ(allegro: RobotHand, mounting: str) -> None:
    model, data = scene(allegro, mounting)
    offwidth = model.vis.global_.offwidth
    with HandRenderer(model, 660, 500) as renderer:  # wider than MuJoCo's default 640 px offscreen buffer
        pictures = {view: renderer.render(data, view) for view in VIEWS}
        assert set(renderer.cameras) == set(VIEWS)
        with pytest.raises(UnknownNameError, match="front"):
            renderer.render(data, "behind")
    assert model.vis.global_.offwidth == offwidth  # the caller's model is left as it was
    for view, image in pictures.items():
        assert image.shape == (500, 660, 3) and image.dtype == np.uint8, view
        if mounting == "palm_down" and view == "palm":  # from under the table: the table's underside
            continue
        assert len(np.unique(image.reshape(-1, 3), axis=0)) > 100, view  # shaded, not a few flat colours
        if mounting == "palm_up":
            drawn = hand_pixels(image)
            assert not drawn[[0, 0, -1, -1], [0, -1, 0, -1]].any(), view  # the backdrop behind, in every corner
        else:  # the table under the hand fills the lower part: look at the dark links only
            drawn = np.asarray((image < 90).all(axis=-1))
            if view != "top":
                assert not hand_pixels(image)[[0, 0], [0, -1]].any(), view  # the backdrop above the table
        rows, columns = np.nonzero(drawn.any(axis=1))[0], np.nonzero(drawn.any(axis=0))[0]
        # centred: the drawn extent's middle near the picture's, and filling a good part of it
        assert abs(0.5 * (rows[0] + rows[-1]) - 250) < 0.2 * 500 and abs(0.5 * (columns[0] + columns[-1]) - 330) < 0.2 * 660, view
        assert max((rows[-1] - rows[0]) / 500, (columns[-1] - columns[0]) / 660) > 0.45, view
    for a in VIEWS:
        for b in VIEWS:
            if a < b and not (mounting == "palm_down" and "palm" in (a, b)):
                assert np.abs(pictures[a].astype(int) - pictures[b]).mean() > 5, (a, b)


def test_the_task_view_shows_the_objects(allegro: RobotHand) -> None:
    for mounting, colour in (("palm_up", (0.85, 0.45, 0.15)), ("palm_down", (0.2, 0.45, 0.85))):
        model, data = scene(allegro, mounting)
        with HandRenderer(model, 320, 240) as renderer:
            image = renderer.render(data, "task").astype(float) / 255
        hue = np.array(colour) / np.max(colour)
        # pixels with the object's hue (any brightness)
        shade = image / np.maximum(image.max(axis=-1, keepdims=True), 1e-6)
        assert (np.abs(shade - hue).max(axis=-1) < 0.12).sum() > 200, mounting


def test_colour_overrides_change_only_that_finger(allegro: RobotHand) -> None:
    from respilot.sim.hand_model import build_hand_spec

    model = build_hand_spec(allegro, "palm_up").compile()
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    parts = finger_geoms(model, allegro)
    assert set(parts) == {"thumb", "index", "middle", "ring", "palm"}
    assert sorted(g for geoms in parts.values() for g in geoms) == list(range(model.ngeom))  # every geom, once
    assert len(parts["index"]) == 5 and len(parts["palm"]) == 1  # four links and the tip sphere
    with HandRenderer(model, 320, 240) as renderer:
        plain = renderer.render(data, "palm")
        red = renderer.render(data, "palm", colours={g: (1.0, 0.0, 0.0, 1.0) for g in parts["index"]})
    changed = np.abs(plain.astype(int) - red).max(axis=-1) > 30
    assert 300 < changed.sum() < 0.2 * changed.size
    reddish = (red[..., 0] > 1.5 * red[..., 1] + 30) & changed
    assert reddish.sum() > 0.8 * changed.sum()


def test_render_configurations(allegro: RobotHand) -> None:
    from respilot.calibration.poses import load_pose_library

    library = load_pose_library(hand=allegro)
    q = np.array([library.pose(name).robot_q_rad for name in ("flat", "fist", "pinch_index_far")])
    pictures = render_configurations(allegro, q, views=("front", "side", "top"), width=200, height=150)
    assert len(pictures) == 3 and all(len(row) == 3 for row in pictures)
    assert all(image.shape == (150, 200, 3) and image.dtype == np.uint8 for row in pictures for image in row)
    for j in range(3):  # in every view a fist's pixels differ from a flat hand's and from the pinch's
        assert np.abs(pictures[0][j].astype(int) - pictures[1][j]).max(axis=-1).mean() > 10
        assert np.abs(pictures[1][j].astype(int) - pictures[2][j]).max(axis=-1).mean() > 3
        # one framing for all: the flat hand (the widest) touches no border of the picture
        drawn = hand_pixels(pictures[0][j])
        assert drawn.mean() > 0.05 and not (drawn[0].any() or drawn[-1].any() or drawn[:, 0].any() or drawn[:, -1].any())
    again = render_configurations(allegro, q[:1], views=("front",), width=200, height=150)
    assert not np.array_equal(again[0][0], pictures[0][0])  # framed on the one configuration, so larger
    coloured = render_configurations(allegro, q[:1], views=("top",), width=200, height=150, colours={"thumb": (0, 0, 1, 1)})
    blue = (coloured[0][0][..., 2].astype(int) - coloured[0][0][..., 0] > 60).sum()
    assert blue > 200
    with pytest.raises(ConfigError, match=r"\(N, 16\)"):
        render_configurations(allegro, np.zeros((2, 15)))
    with pytest.raises(UnknownNameError, match="pinky"):
        render_configurations(allegro, q, colours={"pinky": (1, 0, 0, 1)})
    with pytest.raises(UnknownNameError, match="behind"):
        render_configurations(allegro, q, views=("behind",))


# ------------------------------------------------------------------------------------------ videos
class _Cube(Task):
    name = "cube"
    title = "a cube on the palm, the fingers close around it"
    mounting = "palm_up"
    objects = ("cube",)

    def build_scene(self, spec, hand, mount):  # type: ignore[no-untyped-def]
        body = add_free_body(spec, "cube", mount.to_world(np.array([0.0111 + 0.0251, 0.0, -0.0475])))
        add_box(body, (0.025, 0.025, 0.025), mass_kg=0.05, rgba=(0.85, 0.45, 0.15, 1.0))

    def script(self) -> OperatorScript:
        return OperatorScript.build([(0.0, pose("flat"), "open"), (0.8, pose("power_cylinder"), "close")], tail_s=0.2)

    def score(self, trace):  # type: ignore[no-untyped-def]
        return TaskScore(0.0, None, "not scored")


def decode(path: Path) -> list[np.ndarray]:
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        assert stream.codec_context.pix_fmt == "yuv420p"
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def test_a_video_of_a_run_decodes_to_one_frame_per_interval(allegro: RobotHand, tmp_path: Path) -> None:
    pytest.importorskip("av")
    from respilot.constraints import ConstraintProjector
    from respilot.glove import HUMAN_RANGE_RAD
    from respilot.retarget.joint import JointRetargeter
    from respilot.sim.run import run_task

    pipeline = Pipeline(JointRetargeter(allegro, HUMAN_RANGE_RAD), ConstraintProjector(allegro))
    video = VideoRecorder(tmp_path / "run.mp4", fps=30, width=161, height=121)  # odd sizes are cropped to even
    strip = VideoRecorder(tmp_path / "run.png", fps=10, view="side", width=160, height=120)
    run = run_task(_Cube(), pipeline, observers=[video, strip])
    assert len(run.trace.t) == 300  # 1 s at 300 Hz
    assert video.stride == 10 and len(video.times_s) == 30 and video.frame_rate == 30
    assert strip.stride == 30 and len(strip.times_s) == 10
    assert video.times_s[:2] == pytest.approx([1 / 300, 11 / 300])  # the first tick, then every tenth
    assert not video.frames  # states are kept during the run, drawn when the recorder closes
    assert video.close() == tmp_path / "run.mp4" and strip.close() == tmp_path / "run.png"
    assert len(video.frames) == 30 and len(strip.frames) == 10
    frames = decode(tmp_path / "run.mp4")
    assert len(frames) == 30 and frames[0].shape == (120, 160, 3)
    # the fingers close: the last frame is not the first, and each decodes close to what was rendered
    assert np.abs(frames[-1].astype(int) - frames[0]).mean() > 3
    assert np.abs(frames[-1].astype(int) - video.frames[-1][:120, :160]).mean() < 6
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.mp4", "run.png"]  # no temporary files left
    from PIL import Image

    with Image.open(tmp_path / "run.png") as image:
        assert image.size[0] > 6 * 160 and image.size[1] > 120
    with pytest.raises(ConfigError, match="closed"):
        video(None, None)


def test_long_runs_keep_a_bounded_number_of_frames(allegro: RobotHand, tmp_path: Path) -> None:
    from respilot.sim.hand_model import build_hand_spec
    from respilot.sim.simulation import HandSimulation

    simulation = HandSimulation(allegro, build_hand_spec(allegro, "palm_up"))
    simulation.reset()
    recorder = VideoRecorder(tmp_path / "long.png", fps=300, width=32, height=24, max_frames=8, shadows=False)
    for _ in range(40):
        simulation.step(simulation.q)
        recorder(simulation, None)
    # 40 ticks at one frame a tick would be 40 frames; the recorder halves its rate whenever it passes 8
    assert len(recorder.times_s) <= 8 and recorder.stride == 8
    assert np.allclose(np.diff(recorder.times_s), 8 / 300)
    assert recorder.frame_rate == 300 / 8
    assert recorder.close() == tmp_path / "long.png"
    assert len(recorder.frames) == len(recorder.times_s)


def test_writes_are_atomic(allegro: RobotHand, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    av = pytest.importorskip("av")
    from respilot.sim import video

    frames = [np.full((24, 32, 3), k * 20, dtype=np.uint8) for k in range(10)]
    video.write_mp4(frames, tmp_path / "ok.mp4", 10)
    assert len(decode(tmp_path / "ok.mp4")) == 10
    before = (tmp_path / "ok.mp4").read_bytes()

    class Broken:
        """PyAV whose fourth frame fails (the disk filled up mid-video)."""

        def __init__(self, real: object) -> None:
            self.real = real
            self.frames = 0
            broken = self

            class VideoFrame:
                @staticmethod
                def from_ndarray(array, format):  # type: ignore[no-untyped-def]
                    broken.frames += 1
                    if broken.frames > 3:
                        raise OSError("disk full")
                    return av.VideoFrame.from_ndarray(array, format=format)

            self.VideoFrame = VideoFrame

        def __getattr__(self, name: str) -> object:
            return getattr(self.real, name)

    with pytest.raises(OSError, match="disk full"):
        video.write_mp4(frames, tmp_path / "ok.mp4", 10, av_module=Broken(av))
    with pytest.raises(OSError, match="disk full"):
        video.write_mp4(frames, tmp_path / "new.mp4", 10, av_module=Broken(av))
    assert (tmp_path / "ok.mp4").read_bytes() == before  # the old file is untouched
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.mp4"]  # no partial file, no temporary file

    from PIL import Image

    def broken_save(self, file, format=None, **kwargs):  # type: ignore[no-untyped-def]
        file.write(b"\x89PNG half a file")
        raise OSError("disk full")

    monkeypatch.setattr(Image.Image, "save", broken_save)
    with pytest.raises(OSError, match="disk full"):
        write_strip(frames, tmp_path / "strip.png")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.mp4"]


def test_write_strip_picks_frames_evenly_and_labels_them(tmp_path: Path) -> None:
    from PIL import Image

    frames = [np.full((20, 30, 3), 10 * k, dtype=np.uint8) for k in range(25)]
    path = write_strip(frames, tmp_path / "strip.png", columns=4, count=8)
    with Image.open(path) as image:
        picture = np.asarray(image.convert("RGB"))
    assert picture.shape == (2 * (20 + 6) + 6, 4 * (30 + 6) + 6, 3)
    # the chosen frames are 0, 3, 7, ..., 24: the first and the last, evenly between
    firsts = [picture[6 + r * 26 + 10, 6 + c * 36 + 15, 0] for r in range(2) for c in range(4)]
    assert firsts == [10 * k for k in np.round(np.linspace(0, 24, 8)).astype(int)]
    labelled = write_strip(frames, tmp_path / "labelled.png", labels=[f"{k} s" for k in range(25)])
    with Image.open(labelled) as image:
        assert image.size[1] > 2 * (20 + 6) + 6  # a caption band under each row
    with pytest.raises(ConfigError, match="labels"):
        write_strip(frames, tmp_path / "x.png", labels=["one"])
    with pytest.raises(ConfigError, match="at least one frame"):
        write_strip([], tmp_path / "x.png")
    assert not (tmp_path / "x.png").exists()


def test_rendering_available_is_cached(monkeypatch: pytest.MonkeyPatch) -> None:
    from respilot.sim import gl, render

    assert rendering_available() is True and rendering_unavailable_reason() == ""
    monkeypatch.setattr(gl, "_AVAILABLE", None)
    monkeypatch.setattr(gl, "_UNAVAILABLE_REASON", "")

    def no_context(*args: object, **kwargs: object) -> None:
        raise RuntimeError("no OpenGL here")

    monkeypatch.setattr(mujoco, "Renderer", no_context)
    assert render.rendering_available() is False
    assert "no OpenGL here" in render.rendering_unavailable_reason()
    monkeypatch.setattr(mujoco, "Renderer", lambda *a, **k: pytest.fail("tried twice"))
    assert render.rendering_available() is False  # cached
    with pytest.raises(ConfigError, match="no OpenGL here"):
        render.HandRenderer(None)
