"""Distances between link capsules, obstacles and the other arm, with coal.

Every link is its URDF collision shapes or a capsule (segment + radius) moving with its
joint; each arm adds its held part and a gripper capsule from its flange to the part's
frame. The bodies on an arm's last joint form its hand, which moves rigidly with the held
part. Obstacles are coal spheres, capsules and boxes fixed in the world. Three kinds of
pairs are measured: link-obstacle, arm-arm (one body of each arm) and, with a self check,
self pairs (two bodies of one arm, chosen by solver.self_pairs). A cheap bounding-sphere
test skips pairs that are certainly farther apart than the distance of interest before
coal is asked.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import NamedTuple

import coal
import numpy as np
import pinocchio as pin
from numba import njit

from .errors import NO_DEADLINE, Deadline, InvalidInput
from .geometry import LinkGeometry, rotation_z_to
from .self_pairs import choose_self_pairs
from .spheres import pair_index, sphere_gaps
from .workcell import SHARED, Workcell


@njit(cache=True)
def _arm_moves(q, q_last, lever, shared, split):
    """sum_j lever_j |q_j - q_last_j| over the joints that move each arm (the shared ones,
    j < shared, move both; then arm 1's, j < split, then arm 2's)."""
    first = second = 0.0
    for j in range(q.size):
        move = lever[j] * abs(q[j] - q_last[j])
        if j < shared:
            first += move
            second += move
        elif j < split:
            first += move
        else:
            second += move
    return first, second


@dataclass
class Body:
    """A coal shape rigidly attached to a pinocchio joint (0 for the world). A mesh body's
    `shape` is its convex hull (the planner's: cheap, and its distances are lower bounds of
    the mesh's) and `exact` the mesh itself (the verifier's and the metrics'). The body
    lies within half_length + radius of `center` (shape frame)."""

    arm: int  # 0, 1, or -1 for an obstacle
    joint_id: int
    shape: coal.CollisionGeometry
    local: pin.SE3  # shape frame in the joint frame (or world)
    half_length: float
    radius: float
    hand: bool = False  # moves with the arm's last joint, rigidly with the held part
    center: np.ndarray | None = None  # None: the shape frame's origin
    exact: coal.CollisionGeometry | None = None  # None: `shape` is exact
    name: str = ""  # '<arm>/<link>', '<arm>/gripper', '<arm>/part': how reports name it
    link: int = 0  # its link's place along the arm: 0 the base, k the k-th joint's link


def _geometry_bodies(
    workcell: Workcell, arm_index: int, last_joint: int, shapes: tuple[LinkGeometry, ...]
) -> list[Body]:
    """The bodies of an arm's URDF collision model or held part (the workcell's joints are
    the URDF's, named <arm>/<joint>; shapes fixed to the base link sit in the world at the
    arm's base)."""
    arm = workcell.arms[arm_index]
    bodies = []
    for g in shapes:
        joint_id = workcell.model.getJointId(f"{arm.name}/{g.joint}") if g.joint else 0
        local = g.placement if g.joint else arm.base * g.placement
        exact = None if g.hull is g.shape else g.shape
        bodies.append(
            Body(
                arm_index,
                joint_id,
                g.hull,
                local,
                0.0,
                g.radius,
                joint_id == last_joint,
                g.center,
                exact,
                f"{arm.name}/{'part' if g.link == 'tool' else g.link}",
                _link_place(workcell, arm_index, joint_id),
            )
        )
    return bodies


def _link_place(workcell: Workcell, arm_index: int, joint_id: int) -> int:
    """0 for the base (the world), k for the k-th joint from the world to the arm's tip
    (the shared joints first)."""
    return workcell.chain_joint_ids(arm_index).index(joint_id) + 1 if joint_id else 0


@dataclass(frozen=True)
class Proximity:
    """Closest points of two bodies: distance d (negative when they overlap), the points in
    the world, and the unit normal from body a towards body b."""

    a: int
    b: int
    distance: float
    point_a: np.ndarray
    point_b: np.ndarray
    normal: np.ndarray
    ceiling: float = math.inf  # the most clearance the pair can be asked: a self pair's start


def _capsule_body(
    arm: int,
    joint_id: int,
    a: np.ndarray,
    b: np.ndarray,
    radius: float,
    hand: bool = False,
    name: str = "",
    link: int = 0,
) -> Body:
    axis = b - a
    length = float(np.linalg.norm(axis))
    center = (a + b) / 2
    if length < 1e-9:
        local = pin.SE3(np.eye(3), center)
        return Body(
            arm, joint_id, coal.Sphere(radius), local, 0.0, radius, hand, name=name, link=link
        )
    local = pin.SE3(rotation_z_to(axis / length), center)
    shape = coal.Capsule(radius, length)
    return Body(arm, joint_id, shape, local, length / 2, radius, hand, name=name, link=link)


def obstacle_body(kind: str, params: dict) -> Body:
    """An obstacle from plain parameters: sphere (center, radius), capsule (a, b, radius),
    box (pose: SE3, size)."""
    if kind == "sphere":
        return Body(
            -1,
            0,
            coal.Sphere(params["radius"]),
            pin.SE3(np.eye(3), params["center"]),
            0.0,
            params["radius"],
        )
    if kind == "capsule":
        return _capsule_body(-1, 0, params["a"], params["b"], params["radius"])
    size = params["size"]
    return Body(-1, 0, coal.Box(*size), params["pose"], 0.0, float(np.linalg.norm(size)) / 2)


def _lazy_transforms(placements: np.ndarray):
    """i -> coal's transform of placements[i] (4 x 4), built on first ask (most pairs are
    ruled out by their bounds before coal sees them)."""
    transforms: dict[int, coal.Transform3s] = {}

    def transform(i: int) -> coal.Transform3s:
        if i not in transforms:
            transforms[i] = coal.Transform3s(placements[i, :3, :3], placements[i, :3, 3])
        return transforms[i]

    return transform


def _arm_bodies(workcell: Workcell) -> list[Body]:
    """Both arms' bodies: each arm's URDF shapes or link capsules, then its held part's
    shapes (tool.geometry) and, from the flange to the part's frame, a capsule of the last
    link's radius (the gripper). The last joint's bodies form the arm's hand."""
    last_joints = [ids[-1] for ids in workcell.arm_joint_ids]
    bodies: list[Body] = []
    for arm_index, arm in enumerate(workcell.arms):
        if arm.geometry:
            bodies += _geometry_bodies(workcell, arm_index, last_joints[arm_index], arm.geometry)
        else:
            bodies += [
                _capsule_body(
                    c.arm,
                    c.joint_id,
                    c.a,
                    c.b,
                    c.radius,
                    c.joint_id in last_joints,
                    f"{arm.name}/{arm.chain.joints[c.link].link or c.link + 1}",
                    _link_place(workcell, arm_index, c.joint_id),
                )
                for c in workcell.capsules
                if c.arm == arm_index
            ]
    bodies += [
        _capsule_body(
            SHARED,
            c.joint_id,
            c.a,
            c.b,
            c.radius,
            name=f"shared/{workcell.shared[c.link].link or c.link + 1}",
            link=c.link + 1,
        )
        for c in workcell.capsules
        if c.arm == SHARED
    ]
    for arm_index, arm in enumerate(workcell.arms):
        bodies += _geometry_bodies(workcell, arm_index, last_joints[arm_index], arm.parts)
        flange, tool = arm.chain.tip, arm.chain.tip * arm.tool
        bodies.append(
            _capsule_body(
                arm_index,
                last_joints[arm_index],
                flange.translation,
                tool.translation,
                arm.link_radius[-1],
                hand=True,
                name=f"{arm.name}/gripper",
                link=len(workcell.chain_joint_ids(arm_index)),
            )
        )
    return bodies


def _per_kind(within: float | tuple[float, float, float]) -> tuple[float, float, float]:
    return (within,) * 3 if isinstance(within, (int, float)) else within


class Nearby(NamedTuple):
    """Proximities by kind: links against obstacles (a: a link, b: an obstacle), bodies of
    one arm against the other's, and self pairs (two bodies of one arm); a and b index
    Clearance.links (or .obstacles)."""

    obstacles: list[Proximity]
    arms: list[Proximity]
    selves: list[Proximity]


class Minima(NamedTuple):
    """Least distances by kind (None: no obstacles / no self check)."""

    obstacle: float | None
    arm: float
    selves: float | None


@dataclass(frozen=True)
class SelfCheck:
    """Self pairs to measure: each arm's bodies against each other, except adjacent links,
    pairs that never come within `clearance` + a margin (sampled), pairs touching at home,
    and `allowed` ('<arm>/<link>' names)."""

    clearance: float = 0.0
    allowed: tuple[tuple[str, str], ...] = ()
    start: np.ndarray | None = None  # the plan's start: a pair closer there keeps that much


KINDS = ("obstacle", "arm", "self")


def _only(kind: int) -> tuple[bool, bool, bool]:
    return (kind == 0, kind == 1, kind == 2)


class Clearance:
    """The bodies of a workcell and its obstacles, and their distances at a configuration
    (after pinocchio's forward kinematics has filled data.oMi)."""

    def __init__(
        self,
        workcell: Workcell,
        obstacles: list[Body],
        self_check: SelfCheck | None = None,
        deadline: Deadline = NO_DEADLINE,
    ):
        self.workcell = workcell
        self.links: list[Body] = _arm_bodies(workcell)
        self.obstacles = obstacles
        self._request = coal.DistanceRequest()
        self._result = coal.DistanceResult()
        arms = np.array([b.arm for b in self.links])
        hands = np.array([b.hand for b in self.links])
        # Arm pairs: every body of arm 1 against every body of arm 2, except hand against hand:
        # their distance is fixed by T_R alone (the parts meet by design).
        self.arm_pairs = [
            (int(i), int(j))
            for i in np.flatnonzero(arms == 0)
            for j in np.flatnonzero(arms == 1)
            if not (hands[i] and hands[j])
        ]
        self._obstacle_transforms = [
            coal.Transform3s(o.local.rotation, o.local.translation) for o in obstacles
        ]
        self._obstacle_centers = np.array([o.local.translation for o in obstacles]).reshape(-1, 3)
        self._obstacle_extent = np.array([o.half_length + o.radius for o in obstacles])
        self._link_extent = np.array([b.half_length + b.radius for b in self.links])
        self._body_joints = [b.joint_id for b in self.links]
        self._locals = np.array([b.local.homogeneous for b in self.links])
        self._centers = np.array(
            [np.zeros(3) if b.center is None else b.center for b in self.links]
        )
        self.has_meshes = any(b.exact is not None for b in self.links)
        self._contact_request = coal.CollisionRequest(coal.CollisionRequestFlag.CONTACT, 1)
        self._lever = self._levers()
        self._shared = self.workcell.shared_slice.stop  # the joints before: both arms'
        self._split = self.workcell.arm_slices[0].stop  # the first joint of the second arm
        self._last: tuple[object, np.ndarray, tuple[float, float, float]] | None = None
        link_index, obstacle_index = np.indices((len(self.links), len(obstacles)), dtype=np.int64)
        self._link_obstacle_index = (link_index.ravel(), obstacle_index.ravel())
        self.checks_self = self_check is not None
        if self_check is not None and self_check.clearance > self.largest_self_distance():
            raise InvalidInput(
                ("secondary", "self_clearance"),
                f"{self_check.clearance:g} m can never hold: no two bodies of one arm are ever "
                f"more than {self.largest_self_distance():.3g} m apart",
            )
        self.self_pairs: list[tuple[int, int]] = []
        self.self_exemptions: dict[str, int] = {}  # why candidate self pairs were left out
        if self_check is not None:
            self.self_pairs, self.self_exemptions = choose_self_pairs(self, self_check, deadline)
        self._pair_index = pair_index(self.arm_pairs + self.self_pairs)
        self._self_ceilings = np.full(len(self.self_pairs), math.inf)
        if self_check is not None and self_check.start is not None:
            pin.forwardKinematics(workcell.model, workcell.data, self_check.start)
            self._self_ceilings = np.array(
                [max(0.0, d) for d in self._pair_distances(self.self_pairs, deadline)]
            )

    def pairs(self, kind: int) -> list[tuple[int, int]]:
        """The body pairs of a kind (1: arm, 2: self)."""
        return self.arm_pairs if kind == 1 else self.self_pairs

    def _placements(self) -> tuple[np.ndarray, np.ndarray]:
        """Each body's shape frame in the world (B x 4 x 4), and its bounding sphere's
        centre (B x 3)."""
        oMi = self.workcell.data.oMi
        placements = np.array([oMi[j].homogeneous for j in self._body_joints]) @ self._locals
        centers = placements[:, :3, 3] + np.einsum(
            "bij,bj->bi", placements[:, :3, :3], self._centers
        )
        return placements, centers

    def _distance(
        self, body_a: Body, tf_a: coal.Transform3s, body_b: Body, tf_b: coal.Transform3s
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """(distance, closest point on a, closest point on b, coal's normal from a to b)."""
        result = self._result
        result.clear()
        coal.distance(body_a.shape, tf_a, body_b.shape, tf_b, self._request, result)
        return (
            result.min_distance,
            result.getNearestPoint1(),
            result.getNearestPoint2(),
            np.array(result.normal),
        )

    @staticmethod
    def _normal(
        distance: float,
        point_a: np.ndarray,
        point_b: np.ndarray,
        coal_normal: np.ndarray,
        center_a: np.ndarray,
        center_b: np.ndarray,
    ) -> np.ndarray:
        """The unit normal from a towards b: along the closest points while apart; coal's own
        normal when touching or overlapping (the closest points then cross over, and their
        difference points from b to a); the centre line if coal has none."""
        gap = point_b - point_a
        norm = math.sqrt(gap @ gap)
        if distance > 0.0 and norm >= 1e-9:
            return gap / norm
        gap = coal_normal
        norm = math.sqrt(gap @ gap)
        if norm < 1e-9:
            gap = center_b - center_a
            norm = math.sqrt(gap @ gap)
        return gap / norm if norm > 1e-12 else np.array([1.0, 0.0, 0.0])

    def _bounds(self, centers: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Lower bounds of every link-obstacle, arm and self pair distance (bounding
        spheres)."""
        links, obstacles = self._link_obstacle_index
        obstacle = sphere_gaps(
            centers,
            self._link_extent,
            self._obstacle_centers,
            self._obstacle_extent,
            links,
            obstacles,
        ).reshape(len(self.links), len(self.obstacles))
        i, j = self._pair_index
        pairs = sphere_gaps(centers, self._link_extent, centers, self._link_extent, i, j)
        split = len(self.arm_pairs)
        return obstacle, pairs[:split], pairs[split:]

    def nearby(self, q: np.ndarray, within: float | tuple[float, float, float]) -> Nearby:
        """evaluate(within) at q, or nothing, without looking, while the last evaluation's
        bounding-sphere bounds, less how far the bodies can have moved since, stay beyond
        `within`: a body's centre moves at most sum_j lever_j |q_j - q_j'| (lever: the arm's
        length for a revolute joint, 1 for a prismatic one), so a pair's distance at q is at
        least its bound at q' less both bodies' moves (a self pair: the distal body's move, the
        only one relative to the other)."""
        last = self._last
        if last is not None and last[0] == within:
            first, second = _arm_moves(q, last[1], self._lever, self._shared, self._split)
            obstacle, arm, own = last[2]
            one = max(first, second)
            if obstacle > one and arm > first + second and own > one:
                return Nearby([], [], [])
        nearby, margins = self._evaluate(_per_kind(within))
        self._last = (within, q.copy(), margins)
        return nearby

    def _levers(self) -> np.ndarray:
        """Per joint, a bound on how fast a body centre downstream moves per unit of joint
        motion (m/rad, or 1 for a prismatic joint): the arm's whole length for a revolute
        joint (link offsets, the prismatic joints' strokes, tip, tool); a shared joint's, the
        torso beyond it and the longer arm."""
        wc = self.workcell
        levers = np.empty(wc.dof)
        reach = 0.0
        for arm_index, (arm, part) in enumerate(zip(wc.arms, wc.arm_slices)):
            length = sum(float(np.linalg.norm(j.placement.translation)) for j in arm.chain.joints)
            length += float(np.linalg.norm(arm.chain.tip.translation))
            length += float(np.linalg.norm((arm.chain.tip * arm.tool).translation))
            # A body's centre can sit off its joint's origin (a mesh's bounding box).
            length += max(
                (
                    float(np.linalg.norm(b.local.act(b.center)))
                    for b in self.links
                    if b.arm == arm_index and b.joint_id and b.center is not None
                ),
                default=0.0,
            )
            kinds = [j.kind for j in arm.chain.joints]
            strokes = np.maximum(np.abs(wc.lower[part]), np.abs(wc.upper[part]))
            length += float(sum(x for x, k in zip(strokes, kinds) if k == "prismatic"))
            levers[part] = [1.0 if k == "prismatic" else length for k in kinds]
            reach = max(reach, length)
        # A shared joint moves both arms: out to either tip, through the rest of the torso.
        shared = wc.shared_slice
        strokes = np.maximum(np.abs(wc.lower[shared]), np.abs(wc.upper[shared]))
        torso = sum(float(np.linalg.norm(j.placement.translation)) for j in wc.shared[1:])
        torso += float(sum(x for x, j in zip(strokes, wc.shared) if j.kind == "prismatic"))
        levers[shared] = [1.0 if j.kind == "prismatic" else torso + reach for j in wc.shared]
        self.reach = torso + reach
        return levers

    def _farthest(self) -> list[float]:
        """Per arm (and the shared torso, index SHARED), a bound on how far any of its bodies
        is from its base (a shared model's: the first shared joint), in any configuration:
        the arm's reach (torso included) plus the body's extent, or, fixed to the base, its
        offset and extent."""
        wc, far = self.workcell, [0.0] * (SHARED + 1)
        for body, extent in zip(self.links, self._link_extent):
            centre = np.zeros(3) if body.center is None else body.center
            if body.joint_id:
                reach = self.reach + float(extent)
            else:  # placed in the world at the arm's base
                base = wc.shared_base if wc.shared else wc.arms[body.arm].base
                reach = float(np.linalg.norm(base.actInv(body.local.act(centre)))) + float(extent)
            far[body.arm] = max(far[body.arm], reach)
        return far

    def tool_separation_bound(self) -> float | None:
        """A bound on the distance between the two tools (the held parts' frames) in any
        configuration: the bases' distance and each arm's length to its tool (joint offsets,
        tip, tool, prismatic strokes). None for a shared model (its torso moves both)."""
        wc = self.workcell
        if len(wc.shared):
            return None
        total = float(np.linalg.norm(wc.arms[0].base.translation - wc.arms[1].base.translation))
        for arm, part in zip(wc.arms, wc.arm_slices):
            total += sum(float(np.linalg.norm(j.placement.translation)) for j in arm.chain.joints)
            total += float(np.linalg.norm((arm.chain.tip * arm.tool).translation))
            strokes = np.maximum(np.abs(wc.lower[part]), np.abs(wc.upper[part]))
            kinds = [j.kind for j in arm.chain.joints]
            total += float(sum(x for x, k in zip(strokes, kinds) if k == "prismatic"))
        return total

    def largest_self_distance(self) -> float:
        """A bound on the distance between two bodies of one arm, in any configuration."""
        return 2.0 * max(self._farthest(), default=0.0)

    def largest_arm_distance(self) -> float:
        """A bound on the distance between a body of one arm and one of the other."""
        wc, far = self.workcell, self._farthest()
        if wc.shared:  # both measured from the first shared joint (and its offset)
            offset = float(np.linalg.norm(wc.shared[0].placement.translation))
            return 2.0 * (max(far) + offset)
        first, second = wc.arms[0].base, wc.arms[1].base
        bases = float(np.linalg.norm(first.translation - second.translation))
        return bases + far[0] + far[1]

    def evaluate(self, within: float | tuple[float, float, float] = np.inf) -> Nearby:
        """The proximities of pairs closer than `within` (one distance, or one per kind:
        obstacle, arm, self; -inf leaves a kind out); pairs certainly farther are skipped."""
        return self._evaluate(_per_kind(within))[0]

    def _evaluate(
        self, within: tuple[float, float, float]
    ) -> tuple[Nearby, tuple[float, float, float]]:
        """evaluate's proximities, and how far beyond its `within` the nearest pair of each
        kind surely is (its bounding-sphere bound, for `nearby`; inf for a kind left out)."""
        placements, centers = self._placements()
        obstacle_bound, arm_bound, self_bound = self._bounds(centers)
        obstacle_within, arm_within, self_within = within
        obstacle_margin, arm_margin, self_margin = (
            float(bound.min(initial=np.inf)) - reach if reach > -math.inf else math.inf
            for bound, reach in zip((obstacle_bound, arm_bound, self_bound), within)
        )
        transform = _lazy_transforms(placements)
        obstacle_hits: list[Proximity] = []
        if obstacle_within > -math.inf:
            for i, k in zip(*np.nonzero(obstacle_bound < obstacle_within)):
                d, pa, pb, n = self._distance(
                    self.links[i], transform(i), self.obstacles[k], self._obstacle_transforms[k]
                )
                if d < obstacle_within:
                    normal = self._normal(d, pa, pb, n, centers[i], self._obstacle_centers[k])
                    obstacle_hits.append(Proximity(int(i), int(k), d, pa, pb, normal))
        arm_hits = self._pair_hits(self.arm_pairs, arm_bound, arm_within, transform, centers)
        self_hits = self._pair_hits(
            self.self_pairs, self_bound, self_within, transform, centers, self._self_ceilings
        )
        margins = (obstacle_margin, arm_margin, self_margin)
        return Nearby(obstacle_hits, arm_hits, self_hits), margins

    def _pair_hits(
        self, pairs, bound, within, transform, centers, ceilings=None
    ) -> list[Proximity]:
        """Proximities of the pairs closer than `within`. Self pairs (given `ceilings`) are
        measured on the meshes themselves when their hulls are that close: an arm's links
        nest in each other's concavities, where their hulls overlap."""
        exact = ceilings is not None
        hits: list[Proximity] = []
        if within == -math.inf:
            return hits
        for pair in np.flatnonzero(bound < within):
            i, j = pairs[pair]
            a, b = self.links[i], self.links[j]
            d, pa, pb, n = self._distance(a, transform(i), b, transform(j))
            if exact and d < within and (a.exact is not None or b.exact is not None):
                # The meshes beyond range by coal's contact test (10x cheaper than the
                # distance) ask nothing.
                if self.penetration(a, transform(i), b, transform(j), within) == 0.0:
                    continue
                d, pa, pb, n = self._exact(a, transform(i), b, transform(j))
            if d < within:
                normal = self._normal(d, pa, pb, n, centers[i], centers[j])
                ceiling = math.inf if ceilings is None else float(ceilings[pair])
                hits.append(Proximity(i, j, d, pa, pb, normal, ceiling))
        return hits

    def _pair_distances(
        self, pairs: list[tuple[int, int]], deadline: Deadline = NO_DEADLINE
    ) -> list[float]:
        """The exact distance of each pair at the current placements (thousands of mesh
        pairs on a large model: the deadline is checked as they go)."""
        placements, _ = self._placements()
        transform = _lazy_transforms(placements)
        out = []
        for k, (i, j) in enumerate(pairs):
            if k % 64 == 0:
                deadline.check()
            out.append(
                self._mesh_distance(self.links[i], transform(i), self.links[j], transform(j))
            )
        return out

    def collision_distances(self) -> Minima:
        """Lower bounds of minimum_distances, negative exactly when bodies collide: a mesh
        pair is measured on its meshes only where its hulls overlap."""
        return self.minimum_distances(refine_below=0.0)

    def minimum_distances(self, refine_below: float = math.inf) -> Minima:
        """The least distance of each kind on the meshes themselves, or with
        `refine_below`, on a mesh pair's hulls (a lower bound of its meshes') unless they are
        closer than that."""
        obstacle, arm, selves = (
            None if pair is None else pair[0] for pair in self._least_pairs(refine_below)
        )
        assert arm is not None
        return Minima(obstacle, arm, selves)

    def least_distance(self, kind: int) -> float | None:
        """minimum_distances' value of one kind alone (None: no such pairs)."""
        least = self._least_pairs(math.inf, _only(kind))[kind]
        return None if least is None else least[0]

    def collision_detail(self, kind: int, distance: float) -> str:
        """What collides at the current placements: the closest pair of that kind on the
        exact shapes (`distance`, the lower bound that found it, where none is named)."""
        closest = self.closest_pair(kind)
        if closest is None:
            return f"{KINDS[kind]} distance {distance:.3g} m"
        exact, a, b, _, _ = closest
        return f"{KINDS[kind]} collision: {a} and {b}, distance {exact:.3g} m"

    def closest_pair(self, kind: int) -> tuple[float, str, str, np.ndarray, np.ndarray] | None:
        """The closest pair of a kind at the current placements on the exact shapes: its
        distance, the two bodies' names and their witness points (world); None: no pairs."""
        least = self._least_pairs(math.inf, _only(kind))[kind]
        if least is None or least[1] < 0:
            return None
        placements, _ = self._placements()
        transform = _lazy_transforms(placements)
        index = least[1]
        if kind == 0:
            count = len(self.obstacles)
            link, obstacle = index // count, index % count
            a, tf_a = self.links[link], transform(link)
            b, tf_b = self.obstacles[obstacle], self._obstacle_transforms[obstacle]
            names = (a.name, f"obstacle {obstacle}")
        else:
            i, j = self.pairs(kind)[index]
            a, tf_a, b, tf_b = self.links[i], transform(i), self.links[j], transform(j)
            names = (a.name, b.name)
        exact, point_a, point_b, _ = self._exact(a, tf_a, b, tf_b)
        return exact, names[0], names[1], np.array(point_a), np.array(point_b)

    def _least_pairs(
        self, refine_below: float, kinds: tuple[bool, bool, bool] = (True, True, True)
    ) -> list[tuple[float, int] | None]:
        """Per kind asked, (least distance, its pair's index), best first: each pair waits
        under its best lower bound (bounding spheres, then its hulls' distance), and coal
        measures the next finer one only while that bound is below the least found so far.
        A kind not asked, or absent, is None."""
        placements, centers = self._placements()
        obstacle_bound, arm_bound, self_bound = self._bounds(centers)
        transform = _lazy_transforms(placements)
        out: list[tuple[float, int] | None] = []
        if self.obstacles and kinds[0]:
            count = len(self.obstacles)
            out.append(
                self._least(
                    obstacle_bound.ravel(),
                    lambda index: (
                        self.links[index // count],
                        transform(index // count),
                        self.obstacles[index % count],
                        self._obstacle_transforms[index % count],
                    ),
                    refine_below,
                )
            )
        else:
            out.append(None)
        for kind, bound in ((1, arm_bound), (2, self_bound)):
            if not kinds[kind] or (kind == 2 and not self.checks_self):
                out.append(None)
                continue
            pairs = self.pairs(kind)
            out.append(
                self._least(
                    bound,
                    lambda index, pairs=pairs: (
                        self.links[pairs[index][0]],
                        transform(pairs[index][0]),
                        self.links[pairs[index][1]],
                        transform(pairs[index][1]),
                    ),
                    refine_below,
                )
            )
        return out

    def _least(self, bounds: np.ndarray, pair, refine_below: float) -> tuple[float, int]:
        """The least distance over pairs 0..len(bounds)-1 and its pair (-1: none) (bounds:
        lower bounds of each; pair(index): its two bodies and transforms), branch and bound,
        best first; a mesh pair's hull distance is refined on the meshes when below
        `refine_below`."""
        order = np.argsort(bounds)
        refined: list[tuple[float, int]] = []  # (hull distance, pair) waiting for the meshes
        best, best_pair, next_pair = math.inf, -1, 0
        while True:
            sphere = bounds[order[next_pair]] if next_pair < order.size else math.inf
            hull = refined[0][0] if refined else math.inf
            if min(sphere, hull) >= best:
                return best, best_pair
            if sphere <= hull:  # the pair's shapes as the planner has them (a mesh's hull)
                index = int(order[next_pair])
                next_pair += 1
                a, tf_a, b, tf_b = pair(index)
                result = self._result
                result.clear()
                distance = coal.distance(a.shape, tf_a, b.shape, tf_b, self._request, result)
                if distance < refine_below and (a.exact is not None or b.exact is not None):
                    heapq.heappush(refined, (distance, index))
                elif distance < best:
                    best, best_pair = distance, index
            else:
                _, index = heapq.heappop(refined)
                if refine_below == 0.0:  # collisions only: a contact test is 10x cheaper
                    distance = min(self.penetration(*pair(index)), 0.0)
                else:
                    distance = self._mesh_distance(*pair(index))
                if distance < best:
                    best, best_pair = distance, index

    def penetration(
        self, a: Body, tf_a: coal.Transform3s, b: Body, tf_b: coal.Transform3s, margin: float = 0.0
    ) -> float:
        """Minus the penetration depth of a and b's exact shapes if they are closer than
        `margin`, else 0.0 (coal's contact test, with its security margin)."""
        self._contact_request.security_margin = margin
        contact = coal.CollisionResult()
        shape_a, shape_b = a.exact or a.shape, b.exact or b.shape
        if not coal.collide(shape_a, tf_a, shape_b, tf_b, self._contact_request, contact):
            return 0.0
        return -max(abs(contact.getContact(0).penetration_depth), 1e-9)

    def _mesh_distance(
        self, a: Body, tf_a: coal.Transform3s, b: Body, tf_b: coal.Transform3s
    ) -> float:
        """The distance of a and b on their exact shapes (negative: overlapping)."""
        return self._exact(a, tf_a, b, tf_b)[0]

    def _exact(
        self, a: Body, tf_a: coal.Transform3s, b: Body, tf_b: coal.Transform3s
    ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        """_distance on the exact shapes. Overlapping meshes have no signed distance in coal
        (it reports 0): their contact stands in, its penetration depth, point and normal."""
        result = self._result
        result.clear()
        shape_a, shape_b = a.exact or a.shape, b.exact or b.shape
        distance = coal.distance(shape_a, tf_a, shape_b, tf_b, self._request, result)
        point_a, point_b = result.getNearestPoint1(), result.getNearestPoint2()
        normal = np.array(result.normal)
        if distance <= 0.0:
            contact = coal.CollisionResult()
            self._contact_request.security_margin = 0.0
            if coal.collide(shape_a, tf_a, shape_b, tf_b, self._contact_request, contact):
                touch = contact.getContact(0)
                distance = -max(abs(touch.penetration_depth), 1e-9)
                point_a = point_b = np.array(touch.pos)
                normal = np.array(touch.normal)
        return distance, point_a, point_b, normal
