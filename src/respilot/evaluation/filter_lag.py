"""What a command filter costs and buys: its lag on fast motions and its jitter at rest.

The command filter sits between the retargeting (q_c, at the frame rate) and the robot (q_target, at the
control rate). This module runs a filter on the control clock over a q_c sequence the way the
:class:`~respilot.pipeline.controller.Controller` does (each tick sees the latest q_c, held between
frames) and measures, against the held input:

- lag on fast motions: over each stretch where a joint moves faster than ``fast_rad_s`` (1 rad/s), the
  time shift of the input that best matches the output (least squares, refined between ticks), in ms;
- jitter at rest: on a still input with white sensor noise added, the RMS of the output's change from one
  frame to the next (the input's own is sqrt(2) x the noise);
- residual error at rest: the RMS of output minus the still pose, from 1 s after the hand stopped.

A joint's speed for "fast" is that of q_c averaged over 0.1 s (a full period of a 10 Hz physiological
tremor, which alone reaches about 1 rad/s at 1 deg). :func:`measure_sweep` applies this to the five
synthetic operators' workspace sweeps, retargeted: the lag on the sweeps themselves (with the noise
added to the filter's input), the jitter and residual error on still holds at poses taken from them.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from numpy.typing import NDArray

from respilot.errors import InvalidInputError


class CommandFilter(Protocol):
    def tick(self, q_c: NDArray[np.float64], periods: float = 1.0) -> NDArray[np.float64]: ...
    def reset(self, value: NDArray[np.float64] | None = None) -> None: ...


FilterFactory = Callable[[NDArray[np.float64]], CommandFilter]
"""Builds a filter starting at a given q_target."""

SENSOR_NOISE_DEG = 0.5
"""Assumed white sensor noise of a data glove per joint and frame [deg RMS] (bend sensors and IMU
gloves: a few tenths of a degree to a degree at rest); it is added to q_c, i.e. it is assumed to pass
the retargeting with unit gain."""


@dataclass(frozen=True)
class LagSettings:
    """Attributes:
    fast_rad_s: a joint moves fast above this speed [rad/s].
    smooth_s: the speed is that of q_c averaged over this long [s].
    min_duration_s: shorter fast stretches are left out [s].
    max_shift_s: the largest lag searched for [s].
    """

    fast_rad_s: float = 1.0
    smooth_s: float = 0.1
    min_duration_s: float = 0.1
    max_shift_s: float = 1.0


def _frames(t_s: NDArray[np.float64], q_c: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    t_s, q_c = np.asarray(t_s, dtype=np.float64), np.asarray(q_c, dtype=np.float64)
    if q_c.ndim != 2 or t_s.shape != (q_c.shape[0],) or q_c.shape[0] < 2:
        raise InvalidInputError(f"a q_c sequence is (T,) times and (T, n) joints with T >= 2, got {t_s.shape} and {q_c.shape}")
    if not (np.isfinite(t_s).all() and np.isfinite(q_c).all()):
        raise InvalidInputError("the q_c sequence contains non-finite values")
    if not (np.diff(t_s) > 0).all():
        raise InvalidInputError("the q_c sequence's times must increase")
    return t_s, q_c


def held_input(
    t_s: NDArray[np.float64], q_c: NDArray[np.float64], rate_hz: float
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Tick times from the first frame to the last at ``rate_hz`` and, per tick, the index of the latest
    frame (frames are held between arrivals, as the controller holds the latest q_c)."""
    t_s, q_c = _frames(t_s, q_c)
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidInputError(f"the control rate must be positive, got {rate_hz}")
    ticks = t_s[0] + np.arange(int(np.floor((t_s[-1] - t_s[0]) * rate_hz + 1e-9)) + 1) / rate_hz
    index = np.searchsorted(t_s, ticks + 1e-9, side="right") - 1
    return ticks, index.astype(np.int64)


def run_filter(
    make: FilterFactory,
    t_s: NDArray[np.float64],
    q_c: NDArray[np.float64],
    rate_hz: float,
    initial: NDArray[np.float64] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]:
    """``(tick times, held frame index per tick, (K, n) filter output)`` of a filter ticked at ``rate_hz``
    over the sequence, starting at ``initial`` (default: the first q_c)."""
    ticks, index = held_input(t_s, q_c, rate_hz)
    q_c = np.asarray(q_c, dtype=np.float64)
    flt = make(q_c[0] if initial is None else np.asarray(initial, dtype=np.float64))
    output = np.empty((ticks.size, q_c.shape[1]))
    for k, i in enumerate(index):
        output[k] = flt.tick(q_c[i])
    return ticks, index, output


def frame_speed(t_s: NDArray[np.float64], q_c: NDArray[np.float64], smooth_s: float) -> NDArray[np.float64]:
    """(T, n) absolute joint speed [rad/s] of q_c averaged over ``smooth_s`` (a centred moving average)."""
    t_s, q_c = _frames(t_s, q_c)
    width = max(round(smooth_s / float(np.median(np.diff(t_s)))), 1)
    kernel = np.ones(width) / width
    padded = np.pad(q_c, ((width // 2, width - 1 - width // 2), (0, 0)), mode="edge")
    smooth = np.stack([np.convolve(padded[:, j], kernel, mode="valid") for j in range(q_c.shape[1])], axis=1)
    return np.abs(np.gradient(smooth, t_s, axis=0))


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    edges = np.diff(np.r_[0, mask.astype(np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1).tolist(), np.flatnonzero(edges == -1).tolist(), strict=True))


def best_shift_ticks(reference: NDArray[np.float64], output: NDArray[np.float64], start: int, stop: int, max_shift: int) -> float:
    """The shift s (in ticks, refined between ticks) minimising sum (output[k] - reference[k - s])^2 over
    ``start <= k < stop``; shifts run 0 .. min(max_shift, start)."""
    max_shift = min(max_shift, start)
    windows = sliding_window_view(reference[start - max_shift : stop], stop - start)[::-1]  # row s: shifted by s
    errors = ((windows - output[start:stop]) ** 2).sum(axis=1)
    s = int(np.argmin(errors))
    if 0 < s < max_shift and errors[s] > 0:  # a parabola through the minimum and its neighbours
        left, middle, right = errors[s - 1], errors[s], errors[s + 1]
        curvature = left - 2 * middle + right
        if curvature > 0:
            return s + 0.5 * (left - right) / curvature
    return float(s)


def fast_motion_lags_s(
    t_s: NDArray[np.float64],
    q_c: NDArray[np.float64],
    output: NDArray[np.float64],
    rate_hz: float,
    settings: LagSettings = LagSettings(),
    speed_of: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """The lag [s] of ``output`` (from :func:`run_filter` on this sequence) behind the held ``q_c``, per
    fast stretch of each joint (those starting in the first ``max_shift_s`` are left out). ``speed_of``:
    the (T, n) sequence whose speed decides "fast" (default: ``q_c``; pass the noise-free q_c when
    ``q_c`` carries added noise)."""
    _ticks, index = held_input(t_s, q_c, rate_hz)
    reference = np.asarray(q_c, dtype=np.float64)[index]
    if output.shape != reference.shape:
        raise InvalidInputError(f"the filter output is {output.shape}, the held input {reference.shape}")
    speed = frame_speed(t_s, q_c if speed_of is None else speed_of, settings.smooth_s)[index]
    min_ticks, max_shift = round(settings.min_duration_s * rate_hz), round(settings.max_shift_s * rate_hz)
    lags = []
    for joint in range(reference.shape[1]):
        for start, stop in _runs(speed[:, joint] > settings.fast_rad_s):
            if stop - start >= min_ticks and start >= max_shift:  # every shift searched (a clipped search biases low)
                lags.append(best_shift_ticks(reference[:, joint], output[:, joint], start, stop, max_shift) / rate_hz)
    return np.asarray(lags)


@dataclass(frozen=True)
class RestSettings:
    """A still hold: a ``move_s`` minimum-jerk motion from the previous pose, then still until ``hold_s``;
    measured from ``measure_from_s``."""

    move_s: float = 0.5
    hold_s: float = 3.0
    measure_from_s: float = 1.5


def rest_hold(
    previous: NDArray[np.float64], pose: NDArray[np.float64], frame_rate_hz: float, settings: RestSettings = RestSettings()
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(t_s, q_c)`` of a hold at ``pose`` reached from ``previous`` (noise-free)."""
    t_s = np.arange(round(settings.hold_s * frame_rate_hz) + 1) / frame_rate_hz
    u = np.clip(t_s / settings.move_s, 0.0, 1.0)[:, None]
    progress = u**3 * (10 - 15 * u + 6 * u**2)
    return t_s, previous + progress * (pose - previous)


def rest_measures(
    make: FilterFactory,
    previous: NDArray[np.float64],
    pose: NDArray[np.float64],
    frame_rate_hz: float,
    rate_hz: float,
    noise_rad: NDArray[np.float64],
    settings: RestSettings = RestSettings(),
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(frame-to-frame output changes, output - pose)`` in the measured part of a hold, the filter
    starting at ``previous``; ``noise_rad``: (T, n) noise added to the hold's q_c."""
    t_s, q_c = rest_hold(previous, pose, frame_rate_hz, settings)
    _ticks, index, output = run_filter(make, t_s, q_c + noise_rad, rate_hz, initial=previous)
    at_frames = output[np.searchsorted(index, np.arange(t_s.size), side="right") - 1]  # the command as each frame arrives
    measured = t_s >= settings.measure_from_s
    return np.diff(at_frames[measured], axis=0), at_frames[measured] - pose


def summarise(lags_s: NDArray[np.float64], changes: NDArray[np.float64], errors: NDArray[np.float64]) -> dict[str, Any]:
    """Median and p90 lag [ms], jitter and residual error at rest [deg RMS]."""
    return {
        "lag_median_ms": float(np.median(lags_s) * 1e3) if lags_s.size else float("nan"),
        "lag_p90_ms": float(np.percentile(lags_s, 90) * 1e3) if lags_s.size else float("nan"),
        "fast_segments": int(lags_s.size),
        "jitter_rest_deg": float(np.degrees(np.sqrt(np.mean(changes**2)))),
        "residual_rest_deg": float(np.degrees(np.sqrt(np.mean(errors**2)))),
    }


def measure_sequences(
    filters: Mapping[str, FilterFactory],
    sequences: list[tuple[NDArray[np.float64], NDArray[np.float64]]],
    *,
    rate_hz: float = 300.0,
    noise_deg: float = SENSOR_NOISE_DEG,
    poses_per_sequence: int = 12,
    seed: int = 0,
    lag: LagSettings = LagSettings(),
    rest: RestSettings = RestSettings(),
) -> dict[str, dict[str, Any]]:
    """Each filter on each ``(t_s, q_c)`` sequence (same noise for every filter): {filter: summary}.

    Lag: on the sequence with the noise added, against the noisy held input, "fast" judged on the clean
    one. Rest: holds at ``poses_per_sequence`` poses evenly spaced through each sequence, each reached
    from the one before."""
    rng = np.random.default_rng([seed, 31])
    noise_rad = np.radians(noise_deg)
    noisy, holds = [], []
    for t_s, q_c in sequences:
        t_s, q_c = _frames(t_s, q_c)
        frame_rate_hz = 1.0 / float(np.median(np.diff(t_s)))
        noisy.append(q_c + rng.normal(scale=noise_rad, size=q_c.shape))
        poses = q_c[np.linspace(0, q_c.shape[0] - 1, poses_per_sequence + 1).round().astype(int)]
        n_frames = rest_hold(poses[0], poses[1], frame_rate_hz, rest)[0].size
        for previous, pose in itertools.pairwise(poses):
            holds.append((previous, pose, frame_rate_hz, rng.normal(scale=noise_rad, size=(n_frames, q_c.shape[1]))))
    results = {}
    for name, make in filters.items():
        lags = []
        for (t_s, q_c), q_noisy in zip(sequences, noisy, strict=True):
            output = run_filter(make, t_s, q_noisy, rate_hz)[2]
            lags.append(fast_motion_lags_s(t_s, q_noisy, output, rate_hz, lag, speed_of=q_c))
        changes, errors = [], []
        for previous, pose, frame_rate_hz, noise in holds:
            change, error = rest_measures(make, previous, pose, frame_rate_hz, rate_hz, noise, rest)
            changes.append(change)
            errors.append(error)
        results[name] = summarise(np.concatenate(lags), np.concatenate(changes), np.concatenate(errors))
    return results


def command_filters(rate_hz: float = 300.0, one_euro: Any = None) -> dict[str, FilterFactory]:
    """The two command filters as the controller builds them: the paper's exponential filter (0.01 per
    tick at 300 Hz, the same time constant at another rate) and the One Euro filter (``one_euro``:
    its :class:`~respilot.pipeline.one_euro.OneEuroSettings`, default the documented defaults)."""
    from respilot.pipeline.controller import ControllerConfig
    from respilot.pipeline.filter import ExponentialFilter
    from respilot.pipeline.one_euro import OneEuroFilter, OneEuroSettings

    alpha = ControllerConfig().filter_alpha
    settings = OneEuroSettings() if one_euro is None else one_euro
    return {
        "exponential": lambda initial: ExponentialFilter.for_rate(alpha, 300.0, rate_hz, initial),
        "one_euro": lambda initial: OneEuroFilter(settings, rate_hz, initial),
    }


def sweep_sequences(
    hand: Any, method: str = "hkvm", *, operators: int = 5, seed: int = 0, progress: Callable[[str], None] | None = None
) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """``(t_s, q_c)`` of each synthetic operator's workspace sweep retargeted by ``method`` (``hkvm``, or
    ``resgp`` calibrated on the first operator, the default synthetic operator), at the sweep's frame rate."""
    from respilot.errors import UnknownNameError
    from respilot.evaluation.operators import paper_operators
    from respilot.evaluation.sweep import workspace_sweep
    from respilot.evaluation.workspace_eval import calibrate_profile
    from respilot.factory import build_retargeter
    from respilot.frames import HandFrame

    if method not in ("hkvm", "resgp"):
        raise UnknownNameError("filter evaluation method", method, ("hkvm", "resgp"))
    profiles = paper_operators(seed=seed)[:operators]
    say = progress or (lambda text: None)
    calibration = None
    if method == "resgp":
        say(f"calibrating {profiles[0].name} for Res-GP")
        calibration = calibrate_profile(profiles[0], hand)
    sequences = []
    for profile in profiles:
        retargeter = build_retargeter(method, hand, calibration=calibration)
        t_s, angles = workspace_sweep(profile)
        keypoints = profile.operator.hand.keypoints(angles)
        q_c = np.stack([retargeter.retarget(HandFrame(float(t), a, k)).q for t, a, k in zip(t_s, angles, keypoints, strict=True)])
        say(f"{profile.name}: {len(t_s)} frames retargeted by {method}")
        sequences.append((t_s, hand.clip(q_c)))
    return sequences
