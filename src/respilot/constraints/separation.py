"""Self-collision avoidance in the projection stage: q_c kept clear of the hand's own links (opt-in).

The last step of the constraint projection (q_d in, q_c out, then the filter), run when
``ConstraintConfig.self_collision_margin_m`` is set. The proxies are the hand URDF's collision geometry
(for the Allegro hand a box per link, palm included, and a 12 mm sphere at each fingertip), paired as
:class:`~respilot.hands.collision.SelfCollisionModel` pairs them: proxies of different fingers, or
a finger and the palm, less the structural pairs. When the configuration after the fingertip constraints
has a checked pair closer than the margin, the projection is solved again with those pairs as inequality
constraints::

    q_c = argmin ||q - q_d||^2 + ||q - q_c,prev||^2  s.t.  tip constraints of R_c,  dist_p(q) >= margin  for the pairs p,  limits

The distance is coal's (negative when the proxies overlap) and its gradient is n^T (J_2(w_2) - J_1(w_1)):
n the unit normal from proxy 1 to proxy 2, J_k(w_k) the Jacobian of the witness point w_k fixed to the
proxy's link (from Pinocchio's joint Jacobians). The thumb's and a constrained finger's distal links and
tips are exempt from each other: the fingertip constraint squeezes them into each other on purpose; so are
two constrained fingers' (both held 1 cm from the thumb's tip by pedals, their tips meet at the object; the pinch
intent holds a finger that joins a pinch where its fingertip sphere touches the thumb's instead,
:attr:`~respilot.constraints.ConstraintProjector.grasp_distances_m`, so that both can stay clear). The
thumb's and an unconstrained finger's distal links and tips may touch but not interpenetrate (clearance 0,
not the margin): a pinch without a constraint still closes to contact, as the operator's does.
Frames with every pair clear cost one distance query per pair and leave q_c bit-identical.
"""

from __future__ import annotations

import math
import time
from collections.abc import Collection

import nlopt
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from respilot.constraints.settings import THUMB
from respilot.hands.collision import SelfCollisionModel, pinch_exempt
from respilot.hands.robot import RobotHand

__all__ = ["GJK_TOLERANCE", "PROXIMAL_WEIGHT", "TOUCH_MARGIN_M", "WORKING_BAND_M", "Separation"]

GJK_TOLERANCE = 1e-9
"""coal's GJK/EPA tolerance [m] for the stage's distance queries."""

WORKING_BAND_M = 0.005
"""Pairs within margin + this [m] of each other enter the solve as constraints, not only those closer than
the margin: a pair pushed apart often drives a neighbour together (a finger moved away from one neighbour
towards the other). 5 mm is about a third of the 16 mm gap between neighbouring finger boxes in the open hand."""

TOUCH_MARGIN_M = 0.0
"""The clearance [m] of the thumb's fingertip proxies against an unconstrained finger's: touching allowed."""

PROXIMAL_WEIGHT = 1.0
"""Weight of ``||q - q_c,prev||^2`` beside ``||q - q_d||^2`` in the stage's cost when there is a previous q_c: the
way a collision is resolved cannot change from one frame to the next at a cost tie (another finger moved
aside instead), which would be a step. With q_d held still the answer settles where ||q - q_d||^2 is locally
least while clear (the fixed point meets the stage's own optimality conditions): a lag of about a frame."""

ROUNDS = 3
"""Solves per frame at most: each adds the pairs the previous answer left closer than the margin."""


class Separation:
    """The proxies, the pair distances with their gradients and the SLSQP solve of one projector.

    Args:
        hand: the robot hand (its URDF must carry collision geometry).
        margin_m: the clearance every checked pair keeps [m].
        tolerance_m: a pair counts as clear when its distance is >= margin - tolerance_m.
        max_evals: SLSQP evaluations per solve.
    """

    def __init__(self, hand: RobotHand, margin_m: float, *, tolerance_m: float = 1e-5, max_evals: int = 100) -> None:
        self.hand = hand
        self.margin_m = float(margin_m)
        self.tolerance_m = float(tolerance_m)
        self.max_evals = int(max_evals)
        self.proxies = SelfCollisionModel(hand)
        proxies = self.proxies
        self._model = hand.pinocchio_model
        self._data = self._model.createData()
        self._geometry = proxies.geometry
        self._geometry_data = pin.GeometryData(self._geometry)
        for request in self._geometry_data.distanceRequests:
            # coal's default 1e-6 leaves distance noise of that order: gradients by finite differences
            # and SLSQP's line search need the distance to about a nanometre.
            request.gjk_tolerance = GJK_TOLERANCE
            request.epa_tolerance = GJK_TOLERANCE
        self.pairs = proxies.pairs
        self._q_pin = pin.neutral(self._model)
        self._q_index = np.array([self._model.idx_qs[self._model.getJointId(n)] for n in hand.joint_names], dtype=np.intp)
        self._v_index = np.array([self._model.idx_vs[self._model.getJointId(n)] for n in hand.joint_names], dtype=np.intp)
        joint_ids = [self._model.getJointId(name) for name in hand.joint_names]
        # support[g, j]: joint j (declared order) moves proxy g.
        self._parent = [item.parentJoint for item in self._geometry.geometryObjects]
        self._support = np.zeros((len(self._parent), hand.n_joints))
        for g, parent in enumerate(self._parent):
            walker = parent
            while walker != 0:
                if walker in joint_ids:
                    self._support[g, joint_ids.index(walker)] = 1.0
                walker = self._model.parents[walker]
        self._distal = proxies.distal
        self._groups = proxies.groups
        # The screen: coal's collision test with each pair's clearance as security margin, checked pairs only.
        self._screen = pin.GeometryData(self._geometry)
        for request in self._screen.collisionRequests:
            request.gjk_tolerance = GJK_TOLERANCE
        self._screened: frozenset[str] | None = None
        # Per pair: the clearance it keeps; 0 for the thumb's fingertip against another finger's (see above).
        self.pair_margins_m = np.array([TOUCH_MARGIN_M if self._fingertips_meet(a, b) else self.margin_m for a, b in self.pairs])
        for k, margin in enumerate(self.pair_margins_m):
            self._screen.collisionRequests[k].security_margin = margin - self.tolerance_m
        self._joints_of = {finger: np.arange(hand.n_joints)[hand.fingers[finger]] for finger in hand.fingers}
        self.last_evals = 0
        self.last_solved = False
        """Whether the last :meth:`separate` solved (some pair was closer than the margin)."""

    # ------------------------------------------------------------------------------ distances
    def checked_pairs(self, constrained: Collection[str]) -> list[int]:
        """Indices into :attr:`pairs` checked while the fingers ``constrained`` pinch (the pinch pairs left out)."""
        pinching = set(constrained)
        return [k for k, (a, b) in enumerate(self.pairs) if not self._exempt(a, b, pinching)]

    def any_close(self, q: NDArray[np.float64], constrained: Collection[str]) -> bool:
        """Whether some pair checked while ``constrained`` pinch is closer than the margin at ``q`` (one
        collision query per pair, stopping at the first)."""
        key = frozenset(constrained)
        if key != self._screened:
            self._screen.deactivateAllCollisionPairs()
            for k in self.checked_pairs(key):
                self._screen.activateCollisionPair(k)
            self._screened = key
        self._q_pin[self._q_index] = q
        return bool(pin.computeCollisions(self._model, self._data, self._geometry, self._screen, self._q_pin, True))

    def distances_m(self, q: NDArray[np.float64], pairs: list[int]) -> NDArray[np.float64]:
        """(len(pairs),) signed distances [m] of the pairs at ``q`` (declared order); negative: overlap."""
        self._place(q, jacobians=False)
        return np.array([pin.computeDistance(self._geometry, self._geometry_data, k).min_distance for k in pairs])

    def distance_gradients(self, q: NDArray[np.float64], pairs: list[int]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Signed distances (m,) [m] and their gradients (m, n) over the joints (declared order) at ``q``."""
        self._place(q, jacobians=True)
        twists = self._data.J[:, self._v_index]
        values = np.empty(len(pairs))
        # Per pair: the normal and the witness point on each proxy, with the proxy it moves with and a sign.
        normals, witnesses, proxies = np.empty((2 * len(pairs), 3)), np.empty((2 * len(pairs), 3)), []
        for row, k in enumerate(pairs):
            result = pin.computeDistance(self._geometry, self._geometry_data, k)
            values[row] = result.min_distance
            a, b = self.pairs[k]
            normals[2 * row] = result.normal
            witnesses[2 * row] = result.getNearestPoint2()
            witnesses[2 * row + 1] = result.getNearestPoint1()
            proxies += [b, a]
        normals[1::2] = normals[0::2]
        normals[1::2] *= -1.0
        # d(dist)/dq_j = n . (v_j + w_j x p_b) - n . (v_j + w_j x p_a), and n . (w x p) = w . (p x n).
        rows = normals @ twists[:3] + np.cross(witnesses, normals) @ twists[3:]
        rows *= self._support[proxies]
        gradients = rows[0::2] + rows[1::2]
        return values, gradients

    def _place(self, q: NDArray[np.float64], *, jacobians: bool) -> None:
        self._q_pin[self._q_index] = q
        if jacobians:
            pin.computeJointJacobians(self._model, self._data, self._q_pin)
        else:
            pin.forwardKinematics(self._model, self._data, self._q_pin)
        pin.updateGeometryPlacements(self._model, self._data, self._geometry, self._geometry_data)

    def _exempt(self, a: int, b: int, pinching: set[str]) -> bool:
        return pinch_exempt(self._distal[a] and self._distal[b], self._groups[a], self._groups[b], pinching)

    def _fingertips_meet(self, a: int, b: int) -> bool:
        """Whether proxies a and b are the thumb's distal link or tip and another finger's."""
        return self._distal[a] and self._distal[b] and THUMB in {self._groups[a], self._groups[b]}

    # ---------------------------------------------------------------------------------- solve
    def separate(
        self,
        q_d: NDArray[np.float64],
        q_c: NDArray[np.float64],
        constrained: tuple[str, ...],
        distance_m: float | NDArray[np.float64] | None,
        deadline_s: float | None,
        warm: NDArray[np.float64] | None = None,
    ) -> tuple[NDArray[np.float64], int] | None:
        """q_c moved clear of the hand's own links, or None when it already is (nothing solved).

        Checks ``q_c`` (the answer of the fingertip constraints, within limits) and keeps their tip
        distances at ``distance_m`` (one for all, or one per finger of ``constrained``; None: no tip equality, the
        tips of ``constrained`` only exempt). The
        first solve starts at ``warm`` (the previous frame's q_c, so that a collision is resolved the same
        way frame after frame: SLSQP stays in the basin it was in) or at q_c. Returns the new configuration
        and the number of pairs constrained; the answer is the best point SLSQP evaluated (the least
        violating, then the cheapest).
        """
        self.last_evals = 0
        self.last_solved = self.any_close(q_c, constrained)
        if not self.last_solved:
            return None
        checked = self.checked_pairs(constrained)
        distances = self.distances_m(q_c, checked)
        margins = self.pair_margins_m[checked]
        working = {checked[i] for i in np.flatnonzero(distances < margins + WORKING_BAND_M)}
        q, x0 = q_c.copy(), (q_c if warm is None else warm)
        # closest to q_d and, by the proximal term, to the previous q_c: the same as closest to their weighted mean
        target = q_d if warm is None else (q_d + PROXIMAL_WEIGHT * warm) / (1.0 + PROXIMAL_WEIGHT)
        for _ in range(ROUNDS):
            pairs = sorted(working)
            q = self._solve(target, q, x0, pairs, constrained, distance_m, deadline_s)
            x0 = q
            distances = self.distances_m(q, checked)
            closer = {checked[i] for i in np.flatnonzero(distances < margins - self.tolerance_m)}
            if closer <= working:
                break
            working |= closer
        return q, len(working)

    def _solve(
        self,
        q_d: NDArray[np.float64],
        q_start: NDArray[np.float64],
        x0_q: NDArray[np.float64],
        pairs: list[int],
        constrained: tuple[str, ...],
        distance_m: float | NDArray[np.float64] | None,
        deadline_s: float | None,
    ) -> NDArray[np.float64]:
        hand = self.hand
        margins = self.pair_margins_m[pairs]
        groups = {self._groups[g] for k in pairs for g in self.pairs[k]} & set(self._joints_of)
        held = constrained if distance_m is not None else ()
        if held:
            groups |= {THUMB, *held}
        index = np.sort(np.concatenate([self._joints_of[group] for group in groups]))
        lower, upper = hand.lower_rad[index], hand.upper_rad[index]
        x_d = q_d[index]
        q = q_start.copy()
        tips = [hand.fingertips[f] for f in held]
        thumb = hand.fingertips[THUMB] if held else 0
        positions = np.zeros((len(hand.keypoint_names), 3))
        jacobians = np.zeros((len(hand.keypoint_names), 3, hand.n_joints))
        best = {"x": np.clip(x0_q[index], lower, upper), "violation": math.inf, "cost": math.inf}

        def objective(x: NDArray[np.float64], gradient: NDArray[np.float64]) -> float:
            diff = x - x_d
            if gradient.size:
                gradient[:] = diff
            return 0.5 * float(diff @ diff)

        def separation(result: NDArray[np.float64], x: NDArray[np.float64], gradient: NDArray[np.float64]) -> None:
            q[index] = x
            values, gradients = self.distance_gradients(q, pairs)
            self.last_evals += 1
            result[:] = margins - values
            if gradient.size:
                gradient[:] = -gradients[:, index]
            violation = max(0.0, float(result.max()))
            if tips:
                hand.keypoint_kinematics_into(q, positions, jacobians)
                gaps = np.linalg.norm(positions[tips] - positions[thumb], axis=1)
                violation = max(violation, float(np.abs(gaps - distance_m).max()))
            diff = x - x_d
            cost = float(diff @ diff)
            if not (math.isfinite(violation) and math.isfinite(cost)):
                return
            feasible, best_feasible = violation <= self.tolerance_m, best["violation"] <= self.tolerance_m
            if (feasible and (not best_feasible or cost < best["cost"])) or (
                not feasible and not best_feasible and violation < best["violation"]
            ):
                best.update(x=x.copy(), violation=violation, cost=cost)

        def pinch(result: NDArray[np.float64], x: NDArray[np.float64], gradient: NDArray[np.float64]) -> None:
            q[index] = x
            hand.keypoint_kinematics_into(q, positions, jacobians)
            u = positions[tips] - positions[thumb]
            norms = np.linalg.norm(u, axis=1)
            result[:] = norms - distance_m
            if gradient.size:
                u /= np.maximum(norms, 1e-12)[:, None]
                relative = jacobians[tips][:, :, index] - jacobians[thumb][:, index]
                gradient[:] = np.einsum("mi,min->mn", u, relative)

        opt = nlopt.opt(nlopt.LD_SLSQP, index.size)
        opt.set_exceptions_enabled(False)
        opt.set_lower_bounds(lower)
        opt.set_upper_bounds(upper)
        opt.set_maxeval(self.max_evals)
        opt.set_min_objective(objective)
        opt.add_inequality_mconstraint(separation, np.full(len(pairs), 1e-3 * self.tolerance_m))
        if tips:
            opt.add_equality_mconstraint(pinch, np.full(len(tips), 1e-3 * self.tolerance_m))
        opt.set_ftol_rel(1e-8)
        opt.set_xtol_rel(1e-8)
        if deadline_s is not None:
            opt.set_maxtime(max(deadline_s - time.perf_counter(), 1e-6))
        try:
            opt.optimize(best["x"].copy())
        except (RuntimeError, ValueError):
            pass
        out = q_start.copy()
        out[index] = np.clip(best["x"], lower, upper)
        return out
