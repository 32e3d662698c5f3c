"""The simulated hand: one kinematic source with RobotHand, the mountings, the PD controller, force by set point,
and the errors a broken model or unstable physics give."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from respilot.errors import SimulationError, UnknownNameError
from respilot.hands.robot import RobotHand
from respilot.pipeline.core import Pipeline
from respilot.sim.hand_model import MOUNTINGS, build_hand_spec, mounting
from respilot.sim.physics import SimParameters
from respilot.sim.run import build_task_simulation, run_task
from respilot.sim.script import OperatorScript, pose
from respilot.sim.simulation import HandSimulation
from respilot.sim.tasks import get_task
from respilot.sim.tasks.base import Task, TaskScore, add_box, add_free_body, quat_angle_rad, relative_rotation_axis_angle

mujoco = pytest.importorskip("mujoco")


@pytest.fixture(scope="module")
def palm_up(allegro: RobotHand) -> HandSimulation:
    return HandSimulation(allegro, build_hand_spec(allegro, "palm_up"))


def test_fingertips_agree_with_robot_hand_on_1000_configurations(
    allegro: RobotHand, palm_up: HandSimulation, rng: np.random.Generator
) -> None:
    worst = 0.0
    for _ in range(1000):
        q = rng.uniform(allegro.lower_rad, allegro.upper_rad)
        palm_up.reset(q)
        worst = max(worst, float(np.abs(palm_up.keypoints_palm_m() - allegro.keypoint_positions(q)).max()))
    assert worst < 1e-6


@pytest.mark.parametrize("name", sorted(MOUNTINGS))
def test_mountings_place_the_palm_normal_up_or_down(allegro: RobotHand, name: str) -> None:
    sim = HandSimulation(allegro, build_hand_spec(allegro, name))
    sim.reset()
    palm = sim.keypoints_world_m()[allegro.keypoint_index("palm")]
    flexed = allegro.clip(np.array([0.0, 1.2, 0.0, 0.0] * 3 + [0.3, 0.0, 0.0, 0.0]))
    sim.reset(flexed)
    index_tip = sim.keypoints_world_m()[allegro.keypoint_index("index_tip")]
    up = 1.0 if name == "palm_up" else -1.0
    assert up * (index_tip[2] - palm[2]) > 0.05  # flexion swings the tips along the palm normal: up or down
    assert sim.data.ncon == 0 or name != "palm_up"


def test_no_contact_at_rest(palm_up: HandSimulation) -> None:
    palm_up.reset()
    assert palm_up.data.ncon == 0


def test_unknown_mounting_names_the_known_ones() -> None:
    with pytest.raises(UnknownNameError, match="palm_up"):
        mounting("sideways")


def test_pd_reaches_a_set_point_within_0_02_rad_in_half_a_second(allegro: RobotHand, rng: np.random.Generator) -> None:
    sim = HandSimulation(allegro, build_hand_spec(allegro, "palm_up"))
    for _ in range(5):
        target = np.zeros(allegro.n_joints)
        for finger in ("index", "middle", "ring"):
            part = allegro.finger_slice(finger)
            target[part] = [rng.uniform(-0.1, 0.1), *rng.uniform(0.0, 0.9, size=3)]
        target[allegro.finger_slice("thumb")] = [rng.uniform(0.3, 0.8), *rng.uniform(0.0, 0.5, size=3)]
        target = allegro.clip(target)
        sim.reset()
        for _tick in range(150):  # 0.5 s at 300 Hz, the command applied directly (no filter)
            sim.step(target)
        assert np.abs(sim.q - target).max() < 0.02
        assert np.abs(sim.torque_nm).max() <= sim.params.torque_limit_nm + 1e-12


def _finger_against_a_block(hand: RobotHand) -> HandSimulation:
    spec = build_hand_spec(hand, "palm_up")
    sim = HandSimulation(hand, spec)
    sim.reset()
    tip = sim.keypoints_world_m()[hand.keypoint_index("index_tip")]
    # a fixed block 5 mm above the index fingertip sphere (flexion lifts the palm-up tips)
    block = spec.worldbody.add_body(name="block", pos=[float(tip[0]), float(tip[1]), float(tip[2] + 0.012 + 0.005 + 0.01)])
    add_box(block, (0.02, 0.02, 0.01), friction=0.8)
    return HandSimulation(hand, spec, name="finger against a block")


def test_force_grows_as_the_set_point_moves_into_the_object(allegro: RobotHand) -> None:
    sim = _finger_against_a_block(allegro)
    index = allegro.joint_index("joint_1.0")
    forces = []
    for set_point in (0.02, 0.12, 0.17, 0.22, 0.27):
        sim.reset()
        target = allegro.clip(np.zeros(allegro.n_joints))
        target[index] = set_point
        for _tick in range(150):
            sim.step(target)
        forces.append(sim.contact_force_n("block"))
    assert forces[0] == 0.0  # short of the block: no contact
    assert all(b > a + 0.2 for a, b in itertools.pairwise(forces[1:])), forces
    # about kp * (set point - contact angle) / lever: a few newtons, under the torque limit
    assert 0.5 < forces[-1] < 10.0


def test_a_scene_that_does_not_compile_names_itself(allegro: RobotHand) -> None:
    class Broken(_Still):
        name = "broken"

        def build_scene(self, spec, hand, mount):  # type: ignore[no-untyped-def]
            for _ in range(2):  # two bodies of one name
                add_free_body(spec, "thing", (0.0, 0.0, 0.5))

    with pytest.raises(SimulationError, match="task 'broken'.*could not be built.*repeated name 'thing'"):
        build_task_simulation(Broken(), allegro)

    class Uncompilable(_Still):
        name = "uncompilable"

        def build_scene(self, spec, hand, mount):  # type: ignore[no-untyped-def]
            body = add_free_body(spec, "thing", (0.0, 0.0, 0.5))
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="no_such_mesh")

    with pytest.raises(SimulationError, match="task 'uncompilable' model does not compile.*no_such_mesh"):
        build_task_simulation(Uncompilable(), allegro)


def test_unknown_task_names_the_six() -> None:
    with pytest.raises(UnknownNameError, match="rot_h.*pivot"):
        get_task("juggle")


class _Still(Task):
    name = "still"
    title = "a cube resting on the palm"
    mounting = "palm_up"
    objects = ("cube",)

    def build_scene(self, spec, hand, mount):  # type: ignore[no-untyped-def]
        body = add_free_body(spec, "cube", mount.to_world(np.array([0.0111 + 0.0301, 0.0, -0.0475])))
        add_box(body, (0.03, 0.03, 0.03), mass_kg=0.1)

    def script(self) -> OperatorScript:
        return OperatorScript.build([(0.0, pose("flat"), "open")], tail_s=2.0)

    def score(self, trace):  # type: ignore[no-untyped-def]
        height = trace.object_pose["cube"][:, 2] - trace.object_pose["cube"][0, 2]
        on_palm = bool(np.abs(height).max() < 0.005)  # the fingers may nudge it, but it never leaves the palm
        return TaskScore(1.0 if on_palm else 0.0, float(trace.t[-1]), f"height change up to {np.abs(height).max():.4f} m")


def test_unstable_physics_stops_the_run_and_keeps_the_trace(allegro: RobotHand) -> None:
    from respilot.constraints import ConstraintProjector
    from respilot.glove import HUMAN_RANGE_RAD
    from respilot.retarget.joint import JointRetargeter

    pipeline = Pipeline(JointRetargeter(allegro, HUMAN_RANGE_RAD), ConstraintProjector(allegro))

    def blow_up(sim: HandSimulation, command: object) -> None:
        if len(ticks) == 99:
            sim.data.qvel[:] = np.nan  # what an exploding integration leaves behind
        ticks.append(sim.time_s)

    ticks: list[float] = []
    run = run_task(_Still(), pipeline, observers=[blow_up])
    assert run.score.score == 0.0 and "unstable" in run.score.reason and "non-finite" in run.score.reason
    assert len(run.trace.t) == 100 and run.stats.stopped and run.stats.ticks == 101
    assert np.isfinite(run.trace.q_sim).all()


def test_a_resting_cube_stays_put_under_the_full_stack(allegro: RobotHand) -> None:
    from respilot.constraints import ConstraintProjector
    from respilot.glove import HUMAN_RANGE_RAD
    from respilot.retarget.joint import JointRetargeter

    pipeline = Pipeline(JointRetargeter(allegro, HUMAN_RANGE_RAD), ConstraintProjector(allegro))
    run = run_task(_Still(), pipeline)
    assert run.score.score == 1.0, run.score.reason
    assert len(run.trace.t) == 600 and run.stats.frames == 240  # 2 s at 300 Hz; the glove at 120 Hz


def test_penetration_blow_up_is_named(allegro: RobotHand) -> None:
    spec = build_hand_spec(allegro, "palm_up")
    body = add_free_body(spec, "intruder", MOUNTINGS["palm_up"].to_world(np.array([-0.01, 0.0, -0.0475])))
    add_box(body, (0.02, 0.02, 0.02), mass_kg=0.1)  # starts 3 cm deep inside the palm
    sim = HandSimulation(allegro, spec, name="intruder scene")
    sim.reset()
    with pytest.raises(SimulationError, match=r"intruder scene.*unstable.*interpenetrate"):
        for _ in range(10):
            sim.step(sim.q)


def test_sim_parameters_refuse_a_physics_rate_that_is_not_a_multiple() -> None:
    from respilot.errors import ConfigError

    with pytest.raises(ConfigError, match="whole multiple"):
        SimParameters(physics_rate_hz=1000.0)
    assert SimParameters().substeps == 4


def test_rotation_helpers() -> None:
    half_turn_x = np.array([0.0, 1.0, 0.0, 0.0])
    axis, angle = relative_rotation_axis_angle(np.array([1.0, 0, 0, 0]), half_turn_x)
    assert angle == pytest.approx(np.pi) and abs(axis[0]) == pytest.approx(1.0)
    quarter_z = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    assert quat_angle_rad(quarter_z, quarter_z) == pytest.approx(0.0, abs=1e-7)
    assert quat_angle_rad(np.array([1.0, 0, 0, 0]), quarter_z) == pytest.approx(np.pi / 2)


def test_a_pipeline_reused_for_a_second_run_starts_afresh(allegro: RobotHand) -> None:
    from respilot.constraints import ConstraintProjector
    from respilot.glove import HUMAN_RANGE_RAD
    from respilot.io.toggles import ConstraintToggles
    from respilot.retarget.joint import JointRetargeter

    class Pinching(_Still):
        def script(self) -> OperatorScript:
            return OperatorScript.build([(0.0, pose("flat"), "open")], pedal=[(0.5, "index")], tail_s=1.0)

    toggles = ConstraintToggles(("index", "middle", "ring"))
    pipeline = Pipeline(JointRetargeter(allegro, HUMAN_RANGE_RAD), ConstraintProjector(allegro), toggles)
    first, second = run_task(Pinching(), pipeline), run_task(Pinching(), pipeline)
    for run in (first, second):  # the press turns the index constraint on in both runs, not off in the second
        on = run.trace.constrained[:, 0]
        assert not on[run.trace.t < 0.49].any() and on[run.trace.t > 0.52].all()
