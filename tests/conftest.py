from __future__ import annotations

import numpy as np
import pytest

from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand


@pytest.fixture(scope="session")
def allegro() -> RobotHand:
    return RobotHand.load("allegro_right")


@pytest.fixture(scope="session")
def human() -> HumanHand:
    return HumanHand()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q
