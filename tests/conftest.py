from __future__ import annotations

import argparse
import os
from collections.abc import Callable, Sequence

# One BLAS thread before numpy loads, as respilot itself arranges for its users (see respilot/__init__.py).
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")
if not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before anything imports mujoco

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from respilot.hands.human import HumanHand  # noqa: E402
from respilot.hands.robot import RobotHand  # noqa: E402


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


@pytest.fixture
def fidelity_cli() -> Callable[[Sequence[str]], int]:
    """``respilot evaluate fidelity ARGS`` parsed and run in this process (its exit code; errors raise)."""
    from respilot.cli.evaluate_fidelity import register_fidelity

    parser = argparse.ArgumentParser()
    register_fidelity(parser.add_subparsers())

    def run(argv: Sequence[str]) -> int:
        args = parser.parse_args(["fidelity", *argv])
        return int(args.run(args))

    return run
