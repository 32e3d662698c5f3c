"""The calibration contact sheet: a PNG of every pose, robot beside human, active fingers in green."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import numpy as np
import pytest

from respilot.calibration.poses import load_pose_library
from respilot.calibration.sheet import render_contact_sheet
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


def test_the_sheet_is_a_png_of_the_expected_size(sheet: Path, pixels: np.ndarray) -> None:
    assert sheet.read_bytes()[:8] == PNG_MAGIC
    height, width, _ = pixels.shape
    assert 2000 <= width <= 3000
    assert 3000 <= height <= 4200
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
