"""The calibration contact sheet: a PNG of every pose, robot beside human, active fingers in green.

The robot is drawn as stick figures (``style="sticks"``, and wherever MuJoCo cannot render offscreen) or
as shaded 3D renders of the simulated hand (``style="render"``, the default where it can).
"""

from __future__ import annotations

import dataclasses
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from respilot.calibration.poses import load_pose_library
from respilot.calibration.sheet import CELL_SIZE_IN, COLUMNS, DPI, HEADER_IN, render_contact_sheet
from respilot.calibration.sticks import INACTIVE_COLOUR
from respilot.errors import ConfigError, HandDescriptionError
from respilot.hands.robot import RobotHand

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sheet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("matplotlib")
    path = tmp_path_factory.mktemp("sheet") / "calibration_poses.png"
    assert render_contact_sheet(path, style="sticks") == path
    return path


def read_pixels(path: Path) -> np.ndarray:
    import matplotlib.image

    image = np.asarray(matplotlib.image.imread(path), dtype=np.float64)  # (H, W, 3 or 4) in [0, 1]
    return image[..., :3]


@pytest.fixture(scope="module")
def pixels(sheet: Path) -> np.ndarray:
    return read_pixels(sheet)


@pytest.fixture(scope="module")
def rendered_sheet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("matplotlib")
    pytest.importorskip("mujoco")
    from respilot.sim.render import rendering_available, rendering_unavailable_reason

    if not rendering_available():
        pytest.skip(f"no offscreen rendering here: {rendering_unavailable_reason()}")
    path = tmp_path_factory.mktemp("rendered") / "calibration_poses.png"
    assert render_contact_sheet(path, style="render") == path
    return path


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk."""
    header = path.read_bytes()[:24]
    assert header[:8] == PNG_MAGIC and header[12:16] == b"IHDR"
    width, height = struct.unpack(">II", header[16:24])
    return width, height


def cell(k: int) -> tuple[slice, slice]:
    """Pixel rows and columns of pose ``k``'s cell: the header, then 4 x 6 square cells."""
    row, column = divmod(k, COLUMNS)
    top, size = round(HEADER_IN * DPI), round(CELL_SIZE_IN * DPI)
    return slice(top + row * size, top + (row + 1) * size), slice(column * size, (column + 1) * size)


def test_the_sheet_is_a_png_of_the_expected_size(sheet: Path, pixels: np.ndarray) -> None:
    # 24 poses in 4 columns of 4 in square cells under a 0.6 in header, at 150 dpi
    assert len(load_pose_library()) == 24
    assert png_size(sheet) == (COLUMNS * CELL_SIZE_IN * DPI, 6 * CELL_SIZE_IN * DPI + HEADER_IN * DPI) == (2400, 3690)
    assert pixels.shape == (3690, 2400, 3)
    # Written atomically: no temporary file is left beside it.
    assert [p.name for p in sheet.parent.iterdir()] == [sheet.name]


def test_the_sheet_is_not_blank(pixels: np.ndarray) -> None:
    assert pixels.std() > 0.05
    drawn = (pixels < 0.9).any(axis=-1)
    assert drawn.mean() > 0.02


def test_active_fingers_are_drawn_in_green(pixels: np.ndarray) -> None:
    red, green, blue = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    green_pixels = (green > 0.5) & (red < 0.3) & (blue < 0.4)
    assert green_pixels.sum() > 20_000  # 24 poses, each with at least one active finger on two hands
    grey_pixels = np.abs(pixels - int(INACTIVE_COLOUR[1:3], 16) / 255).max(axis=-1) < 0.03
    size = round(CELL_SIZE_IN * DPI)
    for k, pose in enumerate(load_pose_library().poses):
        rows, columns = cell(k)
        robot, human = slice(columns.start, columns.start + size // 2), slice(columns.start + size // 2, columns.stop)
        # the active fingers are green on both drawings of the pose: the robot (left) and the human (right)
        assert green_pixels[rows, robot].sum() > 500 and green_pixels[rows, human].sum() > 500, pose.id
        # the relaxed fingers are light grey; with all four robot fingers active only the human pinky is
        grey = grey_pixels[rows, columns].sum()
        if len(pose.active_fingers) == 4:
            assert grey < 1500, (pose.id, grey)
        else:
            assert grey > 2000, (pose.id, grey)


def test_the_command_renders_the_same_sheet(sheet: Path, tmp_path: Path, capsys) -> None:
    from respilot.cli import main

    out = tmp_path / "docs" / "poses.png"  # parent folders are created
    assert main(["calibration-sheet", "--out", str(out), "--style", "sticks"]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert out.read_bytes() == sheet.read_bytes()  # rendering is deterministic


def robot_half(k: int) -> tuple[slice, slice]:
    rows, columns = cell(k)
    return rows, slice(columns.start, columns.start + round(CELL_SIZE_IN * DPI) // 2)


def test_the_rendered_sheet_shows_the_simulated_hand(rendered_sheet: Path, sheet: Path) -> None:
    assert png_size(rendered_sheet) == png_size(sheet) == (2400, 3690)
    assert [p.name for p in rendered_sheet.parent.iterdir()] == [rendered_sheet.name]  # written atomically
    pixels, sticks = read_pixels(rendered_sheet), read_pixels(sheet)
    red, green, blue = pixels[..., 0], pixels[..., 1], pixels[..., 2]
    green_pixels = (green > 0.5) & (red < 0.3) & (blue < 0.4)
    # shaded light grey: neutral, between the dark palm and the white page
    brightness = pixels.mean(axis=-1)
    grey_pixels = (pixels.max(axis=-1) - pixels.min(axis=-1) < 0.04) & (brightness > 0.45) & (brightness < 0.95)
    library = load_pose_library()
    robots = []
    for k, pose in enumerate(library.poses):
        rows, robot = robot_half(k)
        picture = pixels[rows, robot]
        robots.append(picture)
        assert len(np.unique(picture.reshape(-1, 3).round(3), axis=0)) > 200, pose.id  # shaded, not flat colours
        assert green_pixels[rows, robot].sum() > 500, pose.id  # the active fingers, green
        grey = grey_pixels[rows, robot].sum()
        if len(pose.active_fingers) == 4:  # only the palm's edges and lit faces
            assert grey < 3500, (pose.id, grey)
        else:  # the relaxed fingers, light grey
            assert grey > 4000, (pose.id, grey)
        # the human beside it is the stick figure, its active fingers green too
        rows, columns = cell(k)
        assert green_pixels[rows, robot.stop : columns.stop].sum() > 500, pose.id
        assert np.abs(picture - sticks[rows, robot]).mean() > 0.01, pose.id  # the robot is not the stick figure
    # the robot's pixels change with its configuration: a fist is not a flat hand
    index = {pose.id: k for k, pose in enumerate(library.poses)}
    assert np.abs(robots[index["fist"]] - robots[index["flat"]]).max(axis=-1).mean() > 0.05
    assert np.abs(robots[index["pinch_index_near"]] - robots[index["pinch_index_far"]]).max(axis=-1).mean() > 0.01


def test_the_command_renders_by_default_where_it_can(rendered_sheet: Path, tmp_path: Path, capsys) -> None:
    from respilot.cli import main

    for argv in ([], ["--style", "render"], ["--style", "auto"]):
        out = tmp_path / f"poses{len(argv)}.png"
        assert main(["calibration-sheet", "--out", str(out), *argv]) == 0
        assert out.read_bytes() == rendered_sheet.read_bytes(), argv  # deterministic
    capsys.readouterr()


def test_without_a_renderer_the_sheet_falls_back_to_stick_figures(
    sheet: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    render = pytest.importorskip("respilot.sim.render")
    monkeypatch.setattr(render, "rendering_available", lambda: False)
    out = tmp_path / "poses.png"
    assert render_contact_sheet(out) == out  # style="auto"
    assert out.read_bytes() == sheet.read_bytes()
    with pytest.raises(ConfigError, match="style 'render' needs MuJoCo"):
        render_contact_sheet(tmp_path / "rendered.png", style="render")
    with pytest.raises(ConfigError, match="unknown drawing style 'shaded'"):
        render_contact_sheet(tmp_path / "rendered.png", style="shaded")
    assert [p.name for p in tmp_path.iterdir()] == ["poses.png"]


def test_a_library_for_another_hand_is_refused(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib")
    hand = RobotHand.load("allegro_right")
    library = dataclasses.replace(load_pose_library(hand=hand), hand="another_hand")
    with pytest.raises(HandDescriptionError, match="another_hand"):
        render_contact_sheet(tmp_path / "sheet.png", library=library, hand=hand)
    assert not list(tmp_path.iterdir())


def test_without_matplotlib_the_error_says_what_to_install(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # A None entry makes importing that module raise ImportError, also where other tests imported it already.
    for name in ["matplotlib", *(n for n in sys.modules if n.startswith("matplotlib."))]:
        monkeypatch.setitem(sys.modules, name, None)
    with pytest.raises(ConfigError, match=r"respilot\[viz\]"):
        render_contact_sheet(tmp_path / "sheet.png")
    assert not (tmp_path / "sheet.png").exists()
