"""The One Euro command filter: its maths, the controller and teleop options, and the lag/jitter measurement."""

from __future__ import annotations

import argparse
import math

import numpy as np
import pytest

from respilot.bench.trajectory import benchmark_trajectory
from respilot.cli import evaluate_filters, teleop
from respilot.errors import ConfigError, InvalidInputError, UnknownNameError
from respilot.evaluation.filter_lag import (
    command_filters,
    fast_motion_lags_s,
    measure_sequences,
    rest_measures,
    run_filter,
    summarise,
    sweep_sequences,
)
from respilot.factory import build_pipeline, build_retargeter
from respilot.frames import HandFrame
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand
from respilot.optim.report import Status
from respilot.pipeline import Controller, ControllerConfig, InMemorySink, LoopRunner, RecordedFrames
from respilot.pipeline.filter import ExponentialFilter
from respilot.pipeline.one_euro import OneEuroFilter, OneEuroSettings

RATE_HZ = 300.0


@pytest.fixture(scope="module")
def hand() -> RobotHand:
    return RobotHand.load("allegro_right")


# ------------------------------------------------------------------------------------------ maths
def test_a_constant_input_converges_at_the_rest_cutoff() -> None:
    settings = OneEuroSettings()
    flt = OneEuroFilter(settings, RATE_HZ, np.zeros(3))
    target = np.array([1.0, -0.5, 0.25])
    for _ in range(600):  # 2 s
        value = flt.tick(target)
    # the first input counts as no motion and the input never moves: the cutoff stays min_cutoff_hz
    expected = target * (1.0 - math.exp(-2 * math.pi * settings.min_cutoff_hz * 2.0))
    np.testing.assert_allclose(value, expected, rtol=1e-9)
    np.testing.assert_array_equal(flt.cutoff_hz, np.full(3, settings.min_cutoff_hz))
    for _ in range(3000):  # 10 s more
        value = flt.tick(target)
    np.testing.assert_allclose(value, target, atol=1e-9)


def test_at_zero_speed_the_cutoff_is_min_cutoff() -> None:
    settings = OneEuroSettings(min_cutoff_hz=0.7, beta=5.0)
    flt = OneEuroFilter(settings, RATE_HZ, np.zeros(2))
    flt.tick(np.array([0.3, 0.3]))  # the first input: no motion
    flt.tick(np.array([0.3, 0.6]))  # joint 1 moves 0.3 rad in a tick
    cutoff = flt.cutoff_hz
    assert cutoff[0] == pytest.approx(0.7)
    a_d = 1 - math.exp(-2 * math.pi * settings.d_cutoff_hz / RATE_HZ)
    assert flt.speed_rad_s[1] == pytest.approx(a_d * 0.3 * RATE_HZ)
    assert cutoff[1] == pytest.approx(0.7 + 5.0 * a_d * 0.3 * RATE_HZ)


def test_a_tick_of_several_periods_matches_several_ticks() -> None:
    fixed = OneEuroSettings(beta=0.0)
    one, three = OneEuroFilter(fixed, RATE_HZ, np.zeros(2)), OneEuroFilter(fixed, RATE_HZ, np.zeros(2))
    q = np.array([1.0, -1.0])
    for _ in range(3):
        one.tick(q)
    three.tick(q, periods=3.0)
    np.testing.assert_allclose(one.value, three.value, rtol=1e-12)  # a fixed cutoff: exact
    adaptive = [OneEuroFilter(OneEuroSettings(), RATE_HZ, np.zeros(1)) for _ in range(2)]
    t = np.arange(0, 1.0, 1 / RATE_HZ)
    for k in range(0, t.size, 3):  # a 2 rad/s ramp: one filter ticks each period, the other every third
        q = np.array([2.0 * t[k]])
        for _ in range(3):
            adaptive[0].tick(q)
        adaptive[1].tick(q, periods=3.0)
    assert abs(adaptive[0].value[0] - adaptive[1].value[0]) < 0.01 * 2.0 * t[-1]
    # the speed estimates differ by about 2 d_cutoff weights: one saw the step two ticks earlier
    assert adaptive[0].speed_rad_s[0] == pytest.approx(adaptive[1].speed_rad_s[0], rel=0.03)
    np.testing.assert_array_equal(adaptive[1].tick(np.array([5.0]), periods=0.0), adaptive[1].value)
    with pytest.raises(ConfigError, match="non-negative number of periods"):
        adaptive[1].tick(np.array([5.0]), periods=-1.0)


def _ramp_lag_s(flt: ExponentialFilter | OneEuroFilter, speed_rad_s: float = 1.0) -> float:
    t = np.arange(0, 4.0, 1 / RATE_HZ)
    q = speed_rad_s * t
    out = np.array([flt.tick(np.array([x]))[0] for x in q])
    return float((q[-1] - out[-1]) / speed_rad_s)  # a first-order low-pass trails a ramp by its time constant


def test_a_large_beta_follows_a_ramp_with_less_lag() -> None:
    exponential = _ramp_lag_s(ExponentialFilter(0.01, np.zeros(1)))
    assert exponential == pytest.approx(-1 / (RATE_HZ * math.log(0.99)), rel=0.01)  # 0.33 s
    default = _ramp_lag_s(OneEuroFilter(OneEuroSettings(), RATE_HZ, np.zeros(1)))
    assert default == pytest.approx(1 / (2 * math.pi * (0.4 + 1.2 * 1.0)), rel=0.03)  # 0.10 s at 1 rad/s
    fast = _ramp_lag_s(OneEuroFilter(OneEuroSettings(beta=20.0), RATE_HZ, np.zeros(1)))
    assert fast < 0.01 < default < 0.35 * exponential
    still = _ramp_lag_s(OneEuroFilter(OneEuroSettings(min_cutoff_hz=0.48, beta=0.0), RATE_HZ, np.zeros(1)))
    assert still == pytest.approx(exponential, rel=0.01)  # beta 0: the exponential filter's 0.48 Hz


def test_reset_and_override() -> None:
    flt = OneEuroFilter(OneEuroSettings(), RATE_HZ, np.zeros(1))
    for x in np.linspace(0, 1, 30):
        flt.tick(np.array([x]))
    speed = flt.speed_rad_s
    flt.override(np.array([0.2]))
    assert flt.value[0] == 0.2 and flt.speed_rad_s == speed  # a speed limit keeps the speed estimate
    np.testing.assert_array_equal(flt.hold(), [0.2])
    flt.reset(np.array([0.5]))
    assert flt.value[0] == 0.5 and flt.speed_rad_s[0] == 0.0
    flt.reset()
    assert flt.value[0] == 0.0


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_cutoff_hz": 0.0}, "min_cutoff_hz must be a positive frequency"),
        ({"min_cutoff_hz": float("nan")}, "min_cutoff_hz must be a positive frequency"),
        ({"d_cutoff_hz": -1.0}, "d_cutoff_hz must be a positive frequency"),
        ({"beta": -0.1}, "beta must be a non-negative number"),
        ({"beta": float("inf")}, "beta must be a non-negative number"),
    ],
)
def test_settings_errors(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        OneEuroSettings(**kwargs)


def test_rate_errors() -> None:
    with pytest.raises(ConfigError, match=r"min_cutoff_hz = 60 Hz must be below half the control rate \(50 Hz\)"):
        ControllerConfig(control_rate_hz=100.0, filter="one_euro", one_euro=OneEuroSettings(min_cutoff_hz=60.0))
    ControllerConfig(control_rate_hz=100.0, one_euro=OneEuroSettings(min_cutoff_hz=60.0))  # not used: fine
    with pytest.raises(ConfigError, match="unknown command filter 'kalman'; known: exponential, one_euro"):
        ControllerConfig(filter="kalman")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="one_euro must be OneEuroSettings"):
        ControllerConfig(filter="one_euro", one_euro={"beta": 1.0})  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="control_rate_hz must be positive"):
        OneEuroFilter(OneEuroSettings(), 0.0, np.zeros(1))


# ------------------------------------------------------------------------------------- controller
def test_the_controller_runs_the_one_euro_filter(hand: RobotHand) -> None:
    assert isinstance(Controller(hand).filter, ExponentialFilter)  # the paper's filter stays the default
    assert Controller(hand).filter.alpha == 0.01
    t, angles = benchmark_trajectory(60, seed=3)
    frames = [HandFrame(float(ti), a, k) for ti, a, k in zip(t, angles, HumanHand().keypoints(angles), strict=True)]
    config = ControllerConfig(filter="one_euro", one_euro=OneEuroSettings(min_cutoff_hz=0.5, beta=2.0))
    controller = Controller(hand, config)
    assert isinstance(controller.filter, OneEuroFilter)
    sink = InMemorySink()
    pipeline = build_pipeline(build_retargeter("hkvm", hand))
    LoopRunner(controller, pipeline, RecordedFrames(frames), sink).run(duration_s=0.5, realtime=False)
    replay = OneEuroFilter(config.one_euro, RATE_HZ, hand.clip(np.zeros(hand.n_joints)))
    moving = [c for c in sink.commands if c.status is not Status.STALE]
    assert len(moving) > 100
    for command in moving:  # replaying the commands' q_c through a filter of its own reproduces every command
        assert command.q_c is not None
        np.testing.assert_allclose(command.q, hand.clip(replay.tick(command.q_c)), atol=1e-12)


def test_the_speed_limit_applies_to_the_one_euro_filter(hand: RobotHand) -> None:
    limit = 0.6
    controller = Controller(
        hand, ControllerConfig(filter="one_euro", one_euro=OneEuroSettings(beta=50.0), max_joint_speed_rad_s=limit)
    )
    result = build_pipeline(build_retargeter("hkvm", hand)).compute_desired_q(
        HandFrame(0.0, np.zeros(20), HumanHand().keypoints(np.zeros(20)))
    )
    far = result._replace(q_c=hand.clip(np.full(hand.n_joints, 1.0)))
    controller.update(far._replace(q_c=hand.clip(np.zeros(hand.n_joints))), received_s=0.0)
    controller.tick(0.0)
    controller.update(far, received_s=0.0)
    q = np.stack([controller.tick(k / RATE_HZ).q for k in range(1, 60)])
    steps = np.abs(np.diff(q, axis=0))
    assert steps.max() <= limit / RATE_HZ + 1e-12 and steps.max() > 0.99 * limit / RATE_HZ
    assert isinstance(controller.filter, OneEuroFilter) and np.abs(controller.filter.speed_rad_s).max() > 1.0


def _teleop_args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    teleop.register(parser.add_subparsers())
    return parser.parse_args(["teleop", "--out", "x.npz", *argv])


def test_teleop_filter_options() -> None:
    assert teleop.controller_config(_teleop_args()) == ControllerConfig()
    config = teleop.controller_config(_teleop_args("--filter", "one-euro", "--one-euro-beta", "2", "--rate", "200"))
    assert config.filter == "one_euro" and config.one_euro == OneEuroSettings(beta=2.0) and config.control_rate_hz == 200
    with pytest.raises(ConfigError, match="--one-euro-min-cutoff set the One Euro filter: add --filter one-euro"):
        teleop.controller_config(_teleop_args("--one-euro-min-cutoff", "1"))
    with pytest.raises(ConfigError, match="one_euro beta must be a non-negative number"):
        teleop.controller_config(_teleop_args("--filter", "one-euro", "--one-euro-beta", "-1"))
    with pytest.raises(ConfigError, match="--filter one-euro applies to runs without --sim"):
        teleop.run(_teleop_args("--filter", "one-euro", "--sim", "rot_v"))


# ------------------------------------------------------------------------------------ measurement
class _Delay:
    """A filter that returns its input from ``ticks`` ticks before (a pure delay)."""

    def __init__(self, ticks: int, initial: np.ndarray) -> None:
        self.queue = [np.array(initial)] * ticks

    def tick(self, q_c: np.ndarray, periods: float = 1.0) -> np.ndarray:
        self.queue.append(np.array(q_c))
        return self.queue.pop(0)

    def reset(self, value: np.ndarray | None = None) -> None:
        pass


def _moves(frame_rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray]:
    """Two joints: after 1 s at rest, four minimum-jerk moves of 1 rad (0.5 rad) in 0.5 s, 1 s holds between."""
    t = np.arange(0, 7.0, 1 / frame_rate_hz)
    since = np.maximum(t - 1.0, 0.0)
    u = np.clip((since % 1.5) / 0.5, 0, 1)
    s = u**3 * (10 - 15 * u + 6 * u**2)
    up = np.floor(since / 1.5) % 2 == 0
    q = np.where(up, s, 1 - s)
    return t, np.stack([q, 0.5 * q], axis=1)


def test_the_lag_of_a_pure_delay_is_found() -> None:
    t, q = _moves()
    for delay_ticks in (0, 9, 30):
        output = run_filter(lambda initial, d=delay_ticks: _Delay(d, initial), t, q, RATE_HZ)[2]
        lags = fast_motion_lags_s(t, q, output, RATE_HZ)
        assert lags.size == 4 * 2  # four moves, two joints (the slower joint peaks at 1.9 rad/s, the faster at 3.75)
        np.testing.assert_allclose(lags, delay_ticks / RATE_HZ, atol=1e-9)
    output = run_filter(lambda initial: _Delay(4, initial), t, q[:, :1] * 0.2, RATE_HZ)[2]  # peak 0.75 rad/s: not fast
    assert fast_motion_lags_s(t, q[:, :1] * 0.2, output, RATE_HZ).size == 0


def test_the_one_euro_filter_lags_less_on_fast_moves() -> None:
    t, q = _moves()
    filters = command_filters(RATE_HZ)
    lag = {
        name: np.median(fast_motion_lags_s(t, q, run_filter(make, t, q, RATE_HZ)[2], RATE_HZ)) for name, make in filters.items()
    }
    assert 0.0 < lag["one_euro"] < 0.5 * lag["exponential"] < 0.2


def test_rest_measures_known_answers() -> None:
    rng = np.random.default_rng(1)
    previous, pose = np.zeros(2), np.array([0.4, -0.2])
    noise = rng.normal(scale=0.01, size=(301, 2))
    passthrough = lambda initial: ExponentialFilter(1.0, initial)  # noqa: E731
    changes, errors = rest_measures(passthrough, previous, pose, 100.0, RATE_HZ, noise)
    np.testing.assert_allclose(changes, np.diff(noise[150:], axis=0), atol=1e-12)  # measured from 1.5 s
    np.testing.assert_allclose(errors, noise[150:], atol=1e-12)
    changes, errors = rest_measures(lambda initial: ExponentialFilter(0.01, initial), previous, pose, 100.0, RATE_HZ, 0 * noise)
    assert np.abs(errors).max() < np.abs(pose).max() * math.exp(-1.0 * 3.0)  # 1 s after the move: under e^-3 of it
    summary = summarise(np.array([0.01, 0.02, 0.03]), np.radians([[1.0], [-1.0]]), np.radians([[2.0]]))
    assert summary["lag_median_ms"] == pytest.approx(20.0) and summary["lag_p90_ms"] == pytest.approx(28.0)
    assert summary["jitter_rest_deg"] == pytest.approx(1.0) and summary["residual_rest_deg"] == pytest.approx(2.0)


def test_measure_sequences_on_synthetic_moves() -> None:
    results = measure_sequences(command_filters(RATE_HZ), [_moves()], poses_per_sequence=3)
    exponential, one_euro = results["exponential"], results["one_euro"]
    assert one_euro["fast_segments"] == exponential["fast_segments"] == 8
    assert one_euro["lag_median_ms"] < 0.5 * exponential["lag_median_ms"]
    input_jitter_deg = math.sqrt(2) * 0.5
    for summary in (exponential, one_euro):  # both take the 0.71 deg of frame-to-frame input noise down 10x or more
        assert summary["jitter_rest_deg"] < 0.1 * input_jitter_deg


def test_measurement_input_errors(hand: RobotHand) -> None:
    t, q = _moves()
    with pytest.raises(InvalidInputError, match="times must increase"):
        run_filter(command_filters()["exponential"], t[::-1], q, RATE_HZ)
    with pytest.raises(InvalidInputError, match="non-finite"):
        run_filter(command_filters()["exponential"], t, q * np.nan, RATE_HZ)
    with pytest.raises(InvalidInputError, match=r"the filter output is \(3, 2\)"):
        fast_motion_lags_s(t, q, np.zeros((3, 2)), RATE_HZ)
    with pytest.raises(UnknownNameError, match="unknown filter evaluation method 'ik'"):
        sweep_sequences(hand, "ik")


def test_evaluate_filters_options() -> None:
    parser = argparse.ArgumentParser()
    evaluate_filters.register(parser.add_subparsers())
    args = parser.parse_args(["filters", "--noise-deg", "-1"])
    with pytest.raises(ConfigError, match="--noise-deg must be a non-negative noise level"):
        args.run(args)
    args = parser.parse_args(["filters", "--rate", "100", "--one-euro-min-cutoff", "80"])
    with pytest.raises(ConfigError, match="min_cutoff_hz = 80 Hz must be below half the control rate"):
        args.run(args)
