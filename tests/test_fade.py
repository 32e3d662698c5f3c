"""The blends of q_c (respilot.pipeline.fade): an engagement's distance ramp and a release's fade last ``blend_s``
seconds by the frames' timestamps, whatever the input rate, and always end."""

from __future__ import annotations

import numpy as np
import pytest

from respilot.errors import InvalidInputError
from respilot.pipeline.fade import CommandFade, DistanceRamp


def ramp_path(rate_hz: float, frames: int, blend_s: float = 0.04, gap_s: float | None = None) -> list[float]:
    """The index's held distance [m] over ``frames`` frames at ``rate_hz`` after it engages at 50 mm (target 10 mm),
    the ramp's clock having seen one frame before (``gap_s`` earlier; default one frame)."""
    ramp = DistanceRamp(blend_s)
    t0 = 1.0
    ramp.distances_m({}, lambda f: 0.0, t0 - (gap_s if gap_s is not None else 1.0 / rate_hz))
    return [ramp.distances_m({"index": 0.010}, lambda f: 0.050, t0 + k / rate_hz)["index"] for k in range(frames)]


def test_the_ramp_lasts_blend_s_at_any_rate() -> None:
    np.testing.assert_allclose(ramp_path(100.0, 5), [0.040, 0.030, 0.020, 0.010, 0.010], atol=1e-12)  # 4 frames
    np.testing.assert_allclose(ramp_path(120.0, 6), [0.05 - 0.04 * k / 4.8 for k in range(1, 5)] + [0.01, 0.01], atol=1e-12)
    # a 30 Hz camera: 33 ms of the 40 ms in the first frame, done in the second (frame-counted, it took 133 ms)
    np.testing.assert_allclose(ramp_path(30.0, 3), [0.050 - 0.040 / 1.2, 0.010, 0.010], atol=1e-12)
    np.testing.assert_allclose(ramp_path(100.0, 9, blend_s=0.08), [0.050 - 0.005 * (k + 1) for k in range(8)] + [0.01])


def test_the_ramp_ends_when_timestamps_stall_or_jump() -> None:
    ramp = DistanceRamp(0.04)
    stalled = [ramp.distances_m({"index": 0.010}, lambda f: 0.050, 2.0)["index"] for _ in range(5)]
    np.testing.assert_allclose(stalled, [0.040, 0.030, 0.020, 0.010, 0.010], atol=1e-12)  # one 100 Hz frame each
    np.testing.assert_allclose(ramp_path(100.0, 1, gap_s=0.5), [0.010])  # after a gap longer than the ramp: at once
    back = DistanceRamp(0.04)
    back.distances_m({}, lambda f: 0.0, 5.0)
    assert back.distances_m({"index": 0.010}, lambda f: 0.050, 1.0)["index"] == pytest.approx(0.040)  # time went back


def test_a_changed_target_ramps_from_where_it_is_held() -> None:
    ramp = DistanceRamp(0.04)
    ramp.distances_m({}, lambda f: 0.0, 0.0)
    assert ramp.distances_m({"index": 0.010}, lambda f: 0.050, 0.01)["index"] == pytest.approx(0.040)
    assert ramp.distances_m({"index": 0.030}, lambda f: 0.050, 0.02)["index"] == pytest.approx(0.0375)  # 40 -> 30 mm


def test_the_fade_lasts_blend_s_at_any_rate() -> None:
    lower, upper, q_d = np.full(1, -1.0), np.full(1, 1.0), np.zeros(1)

    def release(rate_hz: float, frames: int) -> list[float]:
        fade = CommandFade(0.04)
        fade.apply(q_d, np.array([0.8]), lower, upper, t_s=0.0)  # the last output while constrained
        fade.start()  # released
        return [float(fade.apply(q_d, q_d, lower, upper, t_s=(k + 1) / rate_hz)[0]) for k in range(frames)]

    np.testing.assert_allclose(release(100.0, 5), [0.6, 0.4, 0.2, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(release(30.0, 3), [0.8 * (1 - 1 / 1.2), 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(release(120.0, 6), [0.8 * (1 - k / 4.8) for k in range(1, 5)] + [0.0, 0.0], atol=1e-12)


def test_a_fade_without_timestamps_counts_nominal_frames() -> None:
    lower, upper, q_d = np.full(1, -1.0), np.full(1, 1.0), np.zeros(1)
    fade = CommandFade(0.04)
    fade.apply(q_d, np.array([0.8]), lower, upper)
    fade.start()
    assert fade.active
    path = [float(fade.apply(q_d, q_d, lower, upper)[0]) for _ in range(4)]
    np.testing.assert_allclose(path, [0.6, 0.4, 0.2, 0.0], atol=1e-12)
    assert not fade.active


@pytest.mark.parametrize("blend_s", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_durations_are_refused(blend_s: float) -> None:
    with pytest.raises(InvalidInputError, match="blend_s"):
        DistanceRamp(blend_s)
    with pytest.raises(InvalidInputError, match="blend_s"):
        CommandFade(blend_s)
