"""The calibration contact sheet: a PNG of every pose, robot beside human, active fingers in green."""

from __future__ import annotations

import dataclasses
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from respilot.calibration.poses import load_pose_library
from respilot.calibration.sheet import CELL_SIZE_IN, COLUMNS, DPI, HEADER_IN, INACTIVE_COLOUR, render_contact_sheet
from respilot.errors import ConfigError, HandDescriptionError
from respilot.hands.robot import RobotHand

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def sheet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    pytest.importorskip("matplotlib")
    path = tmp_path_factory.mktemp("sheet") / "calibration_poses.png"
    assert render_contact_sheet(path) == path
    return path


@pytest.fixture(scope="module")
def pixels(sheet: Path) -> np.ndarray:
    import matplotlib.image

    image = np.asarray(matplotlib.image.imread(sheet), dtype=np.float64)  # (H, W, 3 or 4) in [0, 1]
    return image[..., :3]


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
    assert main(["calibration-sheet", "--out", str(out)]) == 0
    assert capsys.readouterr().out.strip() == f"wrote {out}"
    assert out.read_bytes() == sheet.read_bytes()  # rendering is deterministic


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
