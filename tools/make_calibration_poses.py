"""Design the 24 Allegro calibration poses and write ``src/respilot/calibration/data/allegro_right_v2.yaml``.

Each pose pairs a robot configuration at the boundary of the Allegro's workspace with the human hand
configuration at the corresponding boundary of the human workspace (paper section 4, "Calibration").
Poses are specified by intent and solved here, on both hands, by the same rules:

- ``pinch(f, where)``: thumb tip and finger f's tip touching (robot: keypoints 24 mm apart, the two
  12 mm fingertip spheres in contact; human: 12 mm, pad to pad), with the pinch point as close to the
  base of finger f as the hand allows without entering the palm (``near``: the finger curled in and the
  thumb brought over to it), as far from the palm centre as the hand allows (``far``: the finger nearly
  straight), or at the midpoint of those two (``half``: the paper's halfway points). The pinching
  finger's spread stays within 10 deg (people pinch without splaying the finger) and, on the robot, the
  thumb's and the finger's medial and distal links keep a capsule diameter (22 mm) apart. Measuring
  ``near`` from each finger's own base, not one palm point, makes the thumb meet each finger where that
  finger is, so the three near pinches are three different thumb configurations (one palm point sends
  the thumb to the same corner of its range for all three: contradictory labels for one thumb input);
  measuring ``far`` from the palm centre keeps the far pinch from becoming a table top (the point
  farthest from a finger's base is reached with the finger straight at 90 deg).
- ``thumb_at(target)``: the thumb tip at a point given in the palm frame (robot in metres; human in
  hand lengths), e.g. down at the base of the palm or out to the side, clear of the space above it.
- explicit joint angles (degrees) for poses that are joint-space extremes (flat hand, fist, spread,
  hook, table-top, hyperextension).

Solutions stay 0.03 rad inside the robot's joint limits and inside the human range of motion, fingers
not in a pose keep a relaxed posture, and fingertips stay out of the palm. Run
``python tools/make_calibration_poses.py`` (needs the installed package); the YAML is committed.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from scipy.optimize import minimize

from respilot.glove import DIGIT_SLICES, HUMAN_RANGE_RAD
from respilot.hands.human import HumanHand
from respilot.hands.robot import RobotHand

OUT = Path(__file__).resolve().parents[1] / "src" / "respilot" / "calibration" / "data" / "allegro_right_v2.yaml"
ROBOT = RobotHand.load("allegro_right")
HUMAN = HumanHand(0.19, 0.085)
MARGIN_RAD = 0.03
ROBOT_TOUCH_M = 0.024  # two 12 mm fingertip spheres in contact (tip keypoints at the sphere centres)
HUMAN_TOUCH_M = 0.012  # pad to pad
ROBOT_PALM_FRONT_X = 0.0111 + 0.012 + 0.006  # palm front face + tip radius + clearance
HUMAN_PALM_FRONT_X = 0.025  # keypoints lie on the bones, about a finger-thickness from the skin
HUMAN_TIPS = {"thumb": 4, "index": 8, "middle": 12, "ring": 16}


_PIN_DATA = ROBOT.pinocchio_model.createData()
# Joint origins along each robot finger after which its medial and distal links run, then the tip frame.
_CHAINS = {
    "index": ("joint_2.0", "joint_3.0", "link_3.0_tip"),
    "middle": ("joint_6.0", "joint_7.0", "link_7.0_tip"),
    "ring": ("joint_10.0", "joint_11.0", "link_11.0_tip"),
    "thumb": ("joint_14.0", "joint_15.0", "link_15.0_tip"),
}
LINK_CLEARANCE_M = 0.022  # two links' 12 mm capsule proxies just touching (less 2 mm of rubber give)


def robot_link_points(q: np.ndarray, finger: str) -> np.ndarray:
    """Points along a robot finger's medial and distal links (palm frame), for a capsule collision proxy."""
    import pinocchio as pin

    model = ROBOT.pinocchio_model
    pin.framesForwardKinematics(model, _PIN_DATA, ROBOT.to_pinocchio(q))
    ends = [_PIN_DATA.oMf[model.getFrameId(name)].translation for name in _CHAINS[finger]]
    s = np.linspace(0.0, 1.0, 5)[:, None]
    return np.vstack([ends[0] + s * (ends[1] - ends[0]), ends[1] + s[1:] * (ends[2] - ends[1])])


def deg(values: list[float]) -> np.ndarray:
    return np.deg2rad(np.asarray(values, dtype=float))


# Relaxed postures for fingers a pose does not label (robot joints, human glove angles).
ROBOT_RELAXED_FINGER = deg([0, 15, 15, 10])
ROBOT_RELAXED_THUMB = deg([40, 20, 15, 10])
HUMAN_RELAXED = np.r_[deg([10, 5, 15, 10]), np.tile(deg([0, 15, 20, 10]), 4)]


def robot_base(overrides: dict[str, list[float]] | None = None) -> np.ndarray:
    q = np.r_[np.tile(ROBOT_RELAXED_FINGER, 3), ROBOT_RELAXED_THUMB]
    for finger, values in (overrides or {}).items():
        q[ROBOT.fingers[finger]] = deg(values)
    return ROBOT.clip(q)


def human_base(overrides: dict[str, list[float]] | None = None) -> np.ndarray:
    angles = HUMAN_RELAXED.copy()
    for digit, values in (overrides or {}).items():
        angles[DIGIT_SLICES[digit]] = deg(values)
    return angles


class Side:
    """One hand's pose solver: which variables, their bounds, tips, touch distance, palm face."""

    def __init__(self, robot: bool) -> None:
        self.robot = robot
        if robot:
            self.lower, self.upper = ROBOT.lower_rad + MARGIN_RAD, ROBOT.upper_rad - MARGIN_RAD
            self.touch, self.palm_x = ROBOT_TOUCH_M, ROBOT_PALM_FRONT_X
        else:
            self.lower, self.upper = HUMAN_RANGE_RAD[:, 0], HUMAN_RANGE_RAD[:, 1]
            self.touch, self.palm_x = HUMAN_TOUCH_M, HUMAN_PALM_FRONT_X

    def finger_base(self, finger: str) -> np.ndarray:
        """Where finger f leaves the palm (robot: its first joint; human: its MCP at rest)."""
        if self.robot:
            model = ROBOT.pinocchio_model
            data = model.createData()
            import pinocchio as pin

            pin.framesForwardKinematics(model, data, ROBOT.to_pinocchio(np.zeros(16)))
            first = ROBOT.joint_names[ROBOT.fingers[finger].start]
            return data.oMi[model.getJointId(first)].translation.copy()
        return HUMAN.keypoints(np.zeros(20))[HUMAN_TIPS[finger] - 3]

    def slice(self, finger: str) -> slice:
        return ROBOT.fingers[finger] if self.robot else DIGIT_SLICES[finger]

    def tips(self, x: np.ndarray) -> dict[str, np.ndarray]:
        if self.robot:
            positions = ROBOT.keypoint_positions(x)
            return {f: positions[ROBOT.fingertips[f]] for f in HUMAN_TIPS}
        keypoints = HUMAN.keypoints(x)
        return {f: keypoints[i] for f, i in HUMAN_TIPS.items()}

    def solve(self, base: np.ndarray, fingers: list[str], cost, constraints, *, spread_deg: float | None = None) -> np.ndarray:  # type: ignore[no-untyped-def]
        index = np.concatenate([np.arange(20)[self.slice(f)] for f in fingers])
        lower, upper = self.lower.copy(), self.upper.copy()
        if spread_deg is not None and not self.robot:
            for f in fingers:
                if f != "thumb":
                    first = self.slice(f).start
                    lower[first] = max(lower[first], -np.deg2rad(spread_deg))
                    upper[first] = min(upper[first], np.deg2rad(spread_deg))

        def full(z: np.ndarray) -> np.ndarray:
            x = base.copy()
            x[index] = z
            return x

        best = None
        for start_fraction in (0.3, 0.5, 0.7):
            start = np.clip(
                self.lower[index] + start_fraction * (self.upper[index] - self.lower[index]), self.lower[index], self.upper[index]
            )
            result = minimize(
                lambda z: cost(full(z)) + 1e-4 * np.sum((z - base[index]) ** 2),
                start,
                method="SLSQP",
                bounds=list(zip(lower[index], upper[index], strict=True)),
                constraints=[{"type": kind, "fun": (lambda z, g=g: g(full(z)))} for kind, g in constraints],
                options={"maxiter": 500, "ftol": 1e-12},
            )
            feasible = all(
                np.all(g(full(result.x)) >= -1e-6) if kind == "ineq" else np.all(np.abs(g(full(result.x))) < 1e-5)
                for kind, g in constraints
            )
            if feasible and (best is None or result.fun < best[0]):
                best = (result.fun, full(result.x))
        if best is None:
            raise RuntimeError(f"no feasible solution for {fingers} on the {'robot' if self.robot else 'human'} hand")
        return best[1]

    def links_apart(self, pairs: list[tuple[str, str]]):  # type: ignore[no-untyped-def]
        """Robot: the medial and distal links of each pair stay a capsule diameter apart (no
        interpenetration beyond the fingertip contact); human: the tips stay a pad apart."""
        if self.robot:

            def gaps(x: np.ndarray) -> np.ndarray:
                out = []
                for a, b in pairs:
                    pa, pb = robot_link_points(x, a), robot_link_points(x, b)
                    out.append(np.linalg.norm(pa[:, None] - pb[None], axis=-1).ravel() - LINK_CLEARANCE_M)
                return np.concatenate(out)

            return ("ineq", gaps)
        return ("ineq", lambda x: np.array([np.linalg.norm(self.tips(x)[a] - self.tips(x)[b]) - self.touch for a, b in pairs]))

    def clear_of_palm(self, fingers: list[str]):  # type: ignore[no-untyped-def]
        return ("ineq", lambda x: np.array([self.tips(x)[f][0] - self.palm_x for f in fingers]))

    def pinch(self, base: np.ndarray, finger: str, where: str, half_target: np.ndarray | None = None) -> np.ndarray:
        fingers = ["thumb", finger]
        touching = ("eq", lambda x: np.linalg.norm(self.tips(x)["thumb"] - self.tips(x)[finger]) - self.touch)

        def centre(x: np.ndarray) -> np.ndarray:
            tips = self.tips(x)
            return 0.5 * (tips["thumb"] + tips[finger])

        origin = self.finger_base(finger)
        constraints = [touching, self.clear_of_palm(fingers)]
        if self.robot:
            constraints.append(self.links_apart([("thumb", finger)]))
        if where == "near":
            return self.solve(base, fingers, lambda x: np.linalg.norm(centre(x) - origin) ** 2, constraints, spread_deg=10)
        if where == "far":
            palm = np.zeros(3) if self.robot else HUMAN.keypoints(np.zeros(20))[9] * [0, 0, 0.5]  # palm centre
            return self.solve(base, fingers, lambda x: -np.linalg.norm(centre(x) - palm), constraints, spread_deg=10)
        assert half_target is not None
        return self.solve(base, fingers, lambda x: np.sum((centre(x) - half_target) ** 2), constraints, spread_deg=10)

    def thumb_at(self, base: np.ndarray, target: np.ndarray) -> np.ndarray:
        return self.solve(
            base, ["thumb"], lambda x: np.sum((self.tips(x)["thumb"] - target) ** 2), [self.clear_of_palm(["thumb"])]
        )

    def grasp(self, base: np.ndarray, fingers: list[str]) -> np.ndarray:
        """All of ``fingers`` pinched together with the thumb (tripod / quadpod), near the middle of the workspace."""
        others = [f for f in fingers if f != "thumb"]
        touching = (
            "ineq",
            lambda x: np.array([1.5 * self.touch - np.linalg.norm(self.tips(x)["thumb"] - self.tips(x)[f]) for f in others]),
        )
        pairs = [(a, b) for i, a in enumerate(fingers) for b in fingers[i + 1 :]]
        return self.solve(
            base,
            fingers,
            lambda x: sum(np.linalg.norm(self.tips(x)["thumb"] - self.tips(x)[f]) ** 2 for f in others),
            [touching, self.clear_of_palm(fingers), self.links_apart(pairs)],
        )


def pinch_family(side: Side, base: np.ndarray, finger: str) -> dict[str, np.ndarray]:
    near = side.pinch(base, finger, "near")
    far = side.pinch(base, finger, "far")
    centre = {k: 0.5 * (side.tips(v)["thumb"] + side.tips(v)[finger]) for k, v in (("near", near), ("far", far))}
    half = side.pinch(base, finger, "half", 0.5 * (centre["near"] + centre["far"]))
    return {"near": near, "half": half, "far": far}


def main() -> None:
    robot, human = Side(True), Side(False)
    poses: list[dict] = []

    def add(pose_id: str, group: str, active: list[str], instruction: str, q: np.ndarray, angles: np.ndarray) -> None:
        ROBOT.check_configuration(q, what=pose_id)
        assert np.all(angles >= HUMAN_RANGE_RAD[:, 0] - 1e-9) and np.all(angles <= HUMAN_RANGE_RAD[:, 1] + 1e-9), pose_id
        poses.append(
            {
                "id": pose_id,
                "group": group,
                "active": active,
                "instruction": instruction,
                "robot_q_deg": [round(float(v), 3) for v in np.rad2deg(q)],
                "human_deg": [round(float(v), 3) for v in np.rad2deg(angles)],
            }
        )

    where_text = {
        "near": "as close to your palm as you can, fingers curled in",
        "half": "halfway between the near and the far pinch",
        "far": "as far from your palm as you can, finger nearly straight",
    }
    for finger in ("index", "middle", "ring"):
        robot_family = pinch_family(robot, robot_base(), finger)
        human_family = pinch_family(human, human_base(), finger)
        for where in ("near", "half", "far"):
            add(
                f"pinch_{finger}_{where}",
                f"pinch_{finger}",
                ["thumb", finger],
                f"Touch the pads of your thumb and {finger} finger {where_text[where]}; relax the other fingers.",
                robot_family[where],
                human_family[where],
            )
    add(
        "tripod",
        "grasp",
        ["thumb", "index", "middle"],
        "Bring the tips of thumb, index and middle finger together as if holding a pen cap.",
        robot.grasp(robot_base(), ["thumb", "index", "middle"]),
        human.grasp(human_base(), ["thumb", "index", "middle"]),
    )
    add(
        "quadpod",
        "grasp",
        ["thumb", "index", "middle", "ring"],
        "Bring the tips of thumb, index, middle and ring finger together around one point (a screwdriver handle).",
        robot.grasp(robot_base(), ["thumb", "index", "middle", "ring"]),
        human.grasp(human_base(), ["thumb", "index", "middle", "ring"]),
    )
    hl = HUMAN.hand_length_m
    flat_fingers = {f: [0, 0, 0, 0] for f in ("index", "middle", "ring")}
    thumb_targets = [
        (
            "thumb_palm_base",
            "Reach your thumb tip down to the base of your palm, near the wrist, below the little finger.",
            np.array([0.035, -0.01, -0.07]),
            np.array([0.15, -0.1, 0.18]) * hl,
        ),
        (
            "thumb_palm_centre",
            "Lay your thumb across the palm with its tip over the middle of the palm (halfway to the base).",
            np.array([0.035, -0.005, -0.045]),
            np.array([0.15, -0.02, 0.25]) * hl,
        ),
        (
            "thumb_out",
            "Stretch your thumb straight out to the side, in the plane of the palm, well away from the fingers.",
            np.array([0.02, 0.16, -0.06]),
            np.array([0.02, 0.6, 0.35]) * hl,
        ),
        (
            "thumb_up",
            "Lift your thumb straight up, away from the palm (as if hitch-hiking with a flat hand).",
            np.array([0.12, 0.05, -0.05]),
            {"thumb": [25, 35, 0, 0]},  # explicit: a straight thumb lifted palmar (a target would let it bend)
        ),
        (
            "thumb_index_side",
            "Press your thumb tip against the side of your index finger's base knuckle.",
            np.array([0.035, 0.06, 0.0]),
            np.array([0.08, 0.2, 0.45]) * hl,
        ),
    ]
    straight_fingers: dict[str, list[float]] = {f: [0, 0, 0, 0] for f in ("index", "middle", "ring", "pinky")}
    for pose_id, instruction, robot_target, human_target in thumb_targets:
        add(
            pose_id,
            "thumb",
            ["thumb"],
            instruction + " Keep the fingers straight.",
            robot.thumb_at(robot_base(flat_fingers), robot_target),
            human_base({**straight_fingers, **human_target})
            if isinstance(human_target, dict)
            else human.thumb_at(human_base(straight_fingers), human_target),
        )
    explicit = [
        (
            "flat",
            "hand",
            ["thumb", "index", "middle", "ring"],
            "Hold your hand flat, fingers straight and together, thumb alongside.",
            {"index": [0, 0, 0, 0], "middle": [0, 0, 0, 0], "ring": [0, 0, 0, 0], "thumb": [16.8, 0, 0, 0]},
            {"thumb": [0, 0, 0, 0], "index": [0, 0, 0, 0], "middle": [0, 0, 0, 0], "ring": [0, 0, 0, 0], "pinky": [0, 0, 0, 0]},
        ),
        (
            "fist",
            "hand",
            ["thumb", "index", "middle", "ring"],
            "Make a tight fist with the thumb wrapped over the fingers (power grasp).",
            {"index": [0, 90, 90, 80], "middle": [0, 90, 90, 80], "ring": [0, 90, 90, 80], "thumb": [75, 50, 50, 40]},
            {
                "thumb": [-10, 35, 60, 50],
                "index": [0, 88, 98, 60],
                "middle": [0, 88, 98, 60],
                "ring": [0, 88, 98, 60],
                "pinky": [0, 88, 98, 60],
            },
        ),
        (
            "power_cylinder",
            "hand",
            ["thumb", "index", "middle", "ring"],
            "Wrap your hand around a large bottle (about 7 cm across).",
            {"index": [0, 45, 45, 35], "middle": [0, 45, 45, 35], "ring": [0, 45, 45, 35], "thumb": [70, 25, 30, 20]},
            {
                "thumb": [20, 20, 25, 20],
                "index": [0, 45, 45, 30],
                "middle": [0, 45, 45, 30],
                "ring": [0, 45, 45, 30],
                "pinky": [0, 45, 45, 30],
            },
        ),
        (
            "spread",
            "hand",
            ["thumb", "index", "ring"],
            "Spread all fingers and the thumb as wide as you can, fingers straight.",
            {"index": [25, 10, 0, 0], "middle": [0, 10, 0, 0], "ring": [-25, 10, 0, 0], "thumb": [16.8, 0, 0, 0]},
            {
                "thumb": [55, -20, 0, 0],
                "index": [38, 5, 0, 0],
                "middle": [5, 5, 0, 0],
                "ring": [-18, 5, 0, 0],
                "pinky": [-30, 5, 0, 0],
            },
        ),
        (
            "claw",
            "fingers",
            ["index", "middle", "ring"],
            "Spread your fingers wide and curl them halfway, like a claw holding a large ball from above.",
            # The Allegro's abduction turns a finger about its own axis: it spreads the fingers only once they bend.
            {"index": [25, 40, 40, 28], "middle": [0, 40, 40, 28], "ring": [-25, 40, 40, 28]},
            {"index": [30, 40, 40, 25], "middle": [5, 40, 40, 25], "ring": [-18, 40, 40, 25], "pinky": [-28, 40, 40, 25]},
        ),
        (
            "hook",
            "fingers",
            ["index", "middle", "ring"],
            "Curl the fingers into a hook: knuckles straight, middle and end joints fully bent.",
            {"index": [0, 0, 92, 85], "middle": [0, 0, 92, 85], "ring": [0, 0, 92, 85]},
            {"index": [0, 0, 98, 75], "middle": [0, 0, 98, 75], "ring": [0, 0, 98, 75], "pinky": [0, 0, 98, 75]},
        ),
        (
            "table_top",
            "fingers",
            ["index", "middle", "ring"],
            "Bend the fingers 90 degrees at the knuckles, keeping them straight (a table top).",
            {"index": [0, 88, 0, 0], "middle": [0, 88, 0, 0], "ring": [0, 88, 0, 0]},
            {"index": [0, 88, 0, 0], "middle": [0, 88, 0, 0], "ring": [0, 88, 0, 0], "pinky": [0, 88, 0, 0]},
        ),
        (
            "hyperextend",
            "fingers",
            ["index", "middle", "ring"],
            "Bend your straight fingers backwards as far as is comfortable.",
            {"index": [0, -9, -8, -11], "middle": [0, -9, -8, -11], "ring": [0, -9, -8, -11]},
            {"index": [0, -40, 0, -8], "middle": [0, -40, 0, -8], "ring": [0, -40, 0, -8], "pinky": [0, -40, 0, -8]},
        ),
    ]
    for pose_id, group, active, instruction, robot_spec, human_spec in explicit:
        add(pose_id, group, active, instruction, robot_base(robot_spec), human_base(human_spec))

    assert len(poses) == 24, len(poses)
    document = {
        "schema": 1,
        "id": "allegro_right_v2",
        "hand": "allegro_right",
        "description": "24 calibration poses for the Allegro right hand: robot configurations at the boundary of the "
        "robot's workspace paired with human configurations at the corresponding boundary of the human workspace "
        "(docs/calibration.md). Angles in degrees: robot in the hand's joint order, human in glove order.",
        "human_hand_m": {"length": HUMAN.hand_length_m, "breadth": HUMAN.hand_breadth_m},
        "poses": poses,
    }
    OUT.parent.mkdir(parents=True, exist_ok=True)
    header = "# Generated by tools/make_calibration_poses.py; edit that script, not this file.\n"
    OUT.write_text(header + yaml.safe_dump(document, sort_keys=False, width=200))
    print(f"wrote {OUT} ({len(poses)} poses)")


if __name__ == "__main__":
    main()
