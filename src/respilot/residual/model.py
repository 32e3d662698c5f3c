"""The residual contract: per robot finger, the operator's digit angles in, V rows out.

A :class:`ResidualModel` is what a residual retargeter adds to any base (paper section 3.2): for each of
its robot fingers ``f`` it reads the operator's glove digit of the same name (four angles) and returns
``|f|`` rows in the paper's representation V(q) = [cos q, sin q]. Added to the base's rows and read back
by a per-row atan2 they give the finger's joints (:class:`~respilot.retarget.residual.ResidualRetargeter`);
the direct baselines read the rows as the finger's joints themselves
(:class:`~respilot.retarget.learned.LearnedRetargeter`). Implementations: a Gaussian process per finger
(:mod:`respilot.residual.gp`) and a neural network per finger (:mod:`respilot.residual.nn`). Models are
fitted from data by the calibration; they know nothing of calibration files or robot hands.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.glove import DIGIT_SLICES, N_GLOVE_ANGLES

__all__ = ["ResidualModel", "digit_index"]


def digit_index(fingers: tuple[str, ...]) -> NDArray[np.intp]:
    """(k, 4) glove-channel indices of the digits the robot fingers read (each finger: the digit of its name)."""
    missing = [f for f in fingers if f not in DIGIT_SLICES]
    if missing:
        raise InvalidInputError(
            f"robot fingers {missing} have no glove digit of the same name (digits: {', '.join(DIGIT_SLICES)})"
        )
    return np.array([np.arange(N_GLOVE_ANGLES)[DIGIT_SLICES[f]] for f in fingers], dtype=np.intp)


class ResidualModel(ABC):
    """Per-finger V rows from the operator's glove angles.

    Attributes:
        fingers: the robot fingers it predicts, in output order.
        rows_per_finger: ``|f|`` for each finger (its joints; two numbers per row).
        kind: the model family (``gp``, ``nn``), used by the factory and in files.
    """

    kind: ClassVar[str]

    def __init__(self, fingers: tuple[str, ...], outputs_per_finger: tuple[int, ...]) -> None:
        """``outputs_per_finger``: each finger's number of outputs, two per V row (2|f|)."""
        if len(fingers) != len(outputs_per_finger) or not fingers:
            raise InvalidInputError(f"a residual model needs one output count per finger, got {fingers} and {outputs_per_finger}")
        odd = {f: t for f, t in zip(fingers, outputs_per_finger, strict=True) if t % 2}
        if odd:
            raise InvalidInputError(f"a {self.kind} model's outputs must be pairs of V-row entries, got {odd}")
        self.fingers = tuple(fingers)
        self.rows_per_finger = tuple(int(t) // 2 for t in outputs_per_finger)

    @property
    def n_rows(self) -> int:
        """Rows of :meth:`predict`'s output: the sum of ``rows_per_finger``."""
        return sum(self.rows_per_finger)

    @abstractmethod
    def predict(self, glove_angles_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n_rows, 2) rows at the (20,) glove angles: each finger's ``|f|`` rows, fingers in order."""

    def finger_rows(self, rows: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
        """:meth:`predict`'s output split per finger ({finger: (|f|, 2)})."""
        out, start = {}, 0
        for finger, count in zip(self.fingers, self.rows_per_finger, strict=True):
            out[finger] = rows[start : start + count]
            start += count
        return out
