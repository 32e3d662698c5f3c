"""Recorded operator sequences (``.npz`` or ``.npy``) in, retargeted robot sequences out.

Input: an ``.npz`` with ``keypoints`` (T, 21, 3) [m], MediaPipe order, any frame (canonicalised per frame),
and/or ``glove_angles`` (T, 20) [rad], glove order, and optionally ``t`` (T,) [s]; or an ``.npy`` array of
keypoints (T, 21, 3) (frames at 100 Hz). Output: ``q`` (T, n) in the hand's joint order, ``joint_names``,
per-frame ``status``, ``cost``, ``time_ms``, plus ``t`` and ``method``. Used by ``respilot retarget``,
``teleop`` and ``evaluate``.

The common camera mistakes are caught here, before a solver sees them: keypoints in millimetres or
centimetres (:mod:`respilot.frames`), MediaPipe's image-normalised landmarks instead of its world
landmarks (:func:`check_not_image_landmarks`), and a left hand given as a right one or the reverse
(:func:`check_side`: a finger's middle joint cannot bend backwards). A replay also needs a time line
that increases, in seconds (:func:`check_timeline`).
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from respilot.errors import InvalidInputError
from respilot.frames import N_KEYPOINTS, HandFrame, canonicalize_keypoints, check_not_image_landmarks
from respilot.glove import N_GLOVE_ANGLES
from respilot.hands.human import HumanHand
from respilot.hands.human_inverse import glove_angles_from_keypoints
from respilot.io.atomic import write_atomic

DEFAULT_RATE_HZ = 100.0


@dataclass(frozen=True)
class Recording:
    """A validated operator sequence. ``keypoints_m`` are as recorded (any frame)."""

    t_s: NDArray[np.float64]
    keypoints_m: NDArray[np.float64] | None
    glove_angles_rad: NDArray[np.float64] | None

    def __len__(self) -> int:
        return int(self.t_s.shape[0])

    def frame(self, i: int, *, side: str = "right") -> HandFrame:
        """Frame ``i`` as a HandFrame (keypoints canonicalised); raises InvalidInputError on bad data."""
        angles = None if self.glove_angles_rad is None else self.glove_angles_rad[i]
        keypoints = None
        if self.keypoints_m is not None:
            keypoints = canonicalize_keypoints(self.keypoints_m[i], side=side)
        return HandFrame(float(self.t_s[i]), angles, keypoints)

    def completed(self, human_hand: HumanHand, *, side: str = "right", derive_angles: bool = True) -> Recording:
        """Both halves for every frame, computed in batch: keypoints canonicalised (or from ``human_hand``
        for angle-only recordings) and glove angles (or from the keypoints by the inverse human model).

        Frames that cannot be converted (non-finite or degenerate data) are left as recorded, so that
        :meth:`frame` still reports them one by one. With ``derive_angles=False`` glove angles are not derived
        from keypoints (for keypoint-based methods, which do not read them).
        """
        if not derive_angles and self.glove_angles_rad is None:
            if self.keypoints_m is None:
                return self
            good = np.isfinite(self.keypoints_m.reshape(len(self), -1)).all(axis=1)
            try:
                canonical = self.keypoints_m.copy()
                canonical[good] = canonicalize_keypoints(self.keypoints_m[good], side=side)
            except InvalidInputError:
                return self
            return _CanonicalRecording(self.t_s, canonical, None)
        good = np.ones(len(self), dtype=bool)
        for array in (self.keypoints_m, self.glove_angles_rad):
            if array is not None:
                good &= np.isfinite(array.reshape(len(self), -1)).all(axis=1)
        keypoints = None if self.keypoints_m is None else self.keypoints_m.copy()
        angles = None if self.glove_angles_rad is None else self.glove_angles_rad.copy()
        rows = np.flatnonzero(good)
        if rows.size == 0:
            return self
        try:
            canonical = (
                human_hand.keypoints(angles[rows])
                if keypoints is None and angles is not None
                else canonicalize_keypoints(keypoints[rows], side=side)  # type: ignore[index]
            )
        except InvalidInputError:
            return self  # a degenerate frame somewhere: fall back to per-frame conversion and its errors
        if keypoints is None:
            keypoints = np.full((len(self), N_KEYPOINTS, 3), np.nan)
        keypoints[rows] = canonical
        if angles is None:
            angles = np.full((len(self), N_GLOVE_ANGLES), np.nan)
            angles[rows] = glove_angles_from_keypoints(canonical)
        return _CanonicalRecording(self.t_s, keypoints, angles)


class _CanonicalRecording(Recording):
    """A recording whose keypoints are already canonical (from :meth:`Recording.completed`)."""

    def frame(self, i: int, *, side: str = "right") -> HandFrame:
        angles = None if self.glove_angles_rad is None else self.glove_angles_rad[i]
        keypoints = None if self.keypoints_m is None else self.keypoints_m[i]
        return HandFrame(float(self.t_s[i]), angles, keypoints)


FORMATS = (
    ".npz with keypoints (T, 21, 3) [m] and/or glove_angles (T, 20) [rad] and optional t (T,) [s], or .npy keypoints (T, 21, 3)"
)


def _open(path: Path) -> object:
    if not path.exists():
        raise InvalidInputError(f"recording {path} does not exist")
    head = path.read_bytes()[:8] if path.is_file() else b""
    if head[:1] in (b"{", b"[") or path.suffix.lower() == ".json":
        raise InvalidInputError(f"recording {path} is JSON; respilot reads an {FORMATS}")
    try:
        return np.load(path, allow_pickle=False)
    except (OSError, ValueError, zipfile.BadZipFile) as error:
        reason = "it holds Python objects, which respilot does not load" if "allow_pickle" in str(error) else str(error)
        raise InvalidInputError(f"recording {path} is not a readable recording ({reason}); respilot reads an {FORMATS}") from None


def load_recording(path: str | Path) -> Recording:
    """Read and check a recording; every error names the file and the offending array."""
    path = Path(path)
    archive = _open(path)
    if isinstance(archive, np.ndarray):
        array = np.asarray(archive, dtype=np.float64) if archive.dtype.kind in "fiu" else None
        if array is None or array.ndim != 3 or array.shape[1:] != (N_KEYPOINTS, 3):
            raise InvalidInputError(
                f"{path}: an .npy recording must be keypoints of shape (T, {N_KEYPOINTS}, 3), got {archive.shape}"
            )
        check_not_image_landmarks(array, path)
        return Recording(np.arange(len(array)) / DEFAULT_RATE_HZ, array, None)
    assert isinstance(archive, np.lib.npyio.NpzFile)
    with archive:
        names = set(archive.files)
        if not names & {"keypoints", "glove_angles"}:
            raise InvalidInputError(f"recording {path} has neither 'keypoints' nor 'glove_angles' (it has: {sorted(names)})")
        keypoints = _float_array(archive, "keypoints", path) if "keypoints" in names else None
        angles = _float_array(archive, "glove_angles", path) if "glove_angles" in names else None
        t_s = _float_array(archive, "t", path) if "t" in names else None
    lengths = set()
    if keypoints is not None:
        if keypoints.ndim != 3 or keypoints.shape[1:] != (N_KEYPOINTS, 3):
            raise InvalidInputError(f"{path}: keypoints must have shape (T, {N_KEYPOINTS}, 3), got {keypoints.shape}")
        lengths.add(keypoints.shape[0])
    if angles is not None:
        if angles.ndim != 2 or angles.shape[1] != N_GLOVE_ANGLES:
            raise InvalidInputError(f"{path}: glove_angles must have shape (T, {N_GLOVE_ANGLES}), got {angles.shape}")
        lengths.add(angles.shape[0])
    if len(lengths) != 1:
        raise InvalidInputError(f"{path}: keypoints and glove_angles have different lengths {sorted(lengths)}")
    (n,) = lengths
    if n == 0:
        raise InvalidInputError(f"{path}: the recording has no frames")
    if t_s is None:
        t_s = np.arange(n) / DEFAULT_RATE_HZ
    elif t_s.shape != (n,):
        raise InvalidInputError(f"{path}: t must have shape ({n},), got {t_s.shape}")
    elif not np.isfinite(t_s).all():
        raise InvalidInputError(f"{path}: t has non-finite values (first at frame {int(np.flatnonzero(~np.isfinite(t_s))[0])})")
    if keypoints is not None:
        check_not_image_landmarks(keypoints, path)
    return Recording(t_s, keypoints, angles)


# PIP flexion below this is not a human finger's (its range starts at 0 deg; the few degrees of laxity some
# people have are far from it): a frame whose index-to-pinky PIPs average below it bends them backwards.
_BACKWARDS_PIP_RAD = -0.35


def check_side(recording: Recording, side: str, source: object) -> None:
    """Refuse keypoints of the other hand: read as the wrong side, a hand's fingers bend backwards.

    Among the frames whose fingers are clearly bent one way or the other (mean PIP flexion beyond 20 deg),
    if most bend backwards the recording is of the other hand. Frames with straight fingers say nothing.
    """
    if recording.keypoints_m is None or side not in ("right", "left"):
        return
    finite = np.isfinite(recording.keypoints_m).all(axis=(1, 2))
    rows = np.flatnonzero(finite)[:: max(1, int(finite.sum()) // 400)]  # a few hundred frames decide
    if rows.size == 0:
        return
    try:
        angles = glove_angles_from_keypoints(recording.keypoints_m[rows], side=side)
    except InvalidInputError:
        return  # a degenerate frame: left to the per-frame errors
    pip = angles[:, [6, 10, 14, 18]].mean(axis=1)
    backwards, forwards = int(np.sum(pip < _BACKWARDS_PIP_RAD)), int(np.sum(pip > -_BACKWARDS_PIP_RAD))
    if backwards > forwards and backwards >= 3:
        other = "left" if side == "right" else "right"
        raise InvalidInputError(
            f"{source}: these keypoints look like a {other} hand: read as a {side} hand its fingers bend backwards in "
            f"{backwards} of {rows.size} sampled frames; pass --side {other}"
        )


def check_timeline(recording: Recording, source: object) -> None:
    """A replay needs ``t`` in seconds, strictly increasing (a frame rate between 1 Hz and 10 kHz)."""
    steps = np.diff(recording.t_s)
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        k = int(bad[0]) + 1
        raise InvalidInputError(
            f"{source}: t must increase from frame to frame, but frame {k} (t = {recording.t_s[k]:.6g}) is not after "
            f"frame {k - 1} (t = {recording.t_s[k - 1]:.6g})"
        )
    if steps.size:
        step = float(np.median(steps))
        if step > 1.0:
            unit = " (is it in milliseconds?)" if 1.0 < step <= 1000.0 else ""
            raise InvalidInputError(f"{source}: t must be in seconds, but its median step is {step:.6g}{unit}")
        if step < 1e-4:
            raise InvalidInputError(
                f"{source}: t must be in seconds, but its median step is {step:.3g} (a frame rate above 10 kHz)"
            )


def _float_array(archive: np.lib.npyio.NpzFile, key: str, path: Path) -> NDArray[np.float64]:
    try:
        return np.asarray(archive[key], dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InvalidInputError(f"{path}: {key} is not numeric: {error}") from None


def save_retargeted(
    path: str | Path,
    *,
    q: NDArray[np.float64],
    joint_names: tuple[str, ...],
    status: list[str],
    cost: NDArray[np.float64],
    time_ms: NDArray[np.float64],
    t_s: NDArray[np.float64],
    method: str,
) -> None:
    """Write a retargeted sequence atomically."""

    def write(file: object) -> None:
        np.savez(
            file,  # type: ignore[arg-type]
            q=q,
            joint_names=np.array(joint_names),
            status=np.array(status),
            cost=cost,
            time_ms=time_ms,
            t=t_s,
            method=np.array(method),
        )

    write_atomic(path, write)
