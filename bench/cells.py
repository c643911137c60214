"""Cells that are feasible by construction, and cells infeasible on purpose, for
bench/bench_cells.py and the tests.

Each cell is built and checked here with pinocchio and coal on the arms' original
example-robot-data URDFs (the PUMA 560: link capsules by the README's rule, on a pinocchio
model made here from its DH table), never with Tandem's own code:

- the bases face each other (arm 2 turned half a turn about z) at a drawn distance;
- the start: arm 1's tool drawn in front of it, arm 2's by IK facing it, parts apart;
- a witness: the joint path that follows the task's own relative reference (an approach's
  straight line in T_R, a move's legs, a screw's helix: R0 exp(f w), p0 + f d, as API.md
  defines them) by Newton steps on J_R, within the limits and clear of collision at every
  step (arm pairs but the two hands, and obstacles, on the meshes' convex hulls, which
  contain the meshes);
- the request asks what the witness keeps: the arm clearance is the witness's least arm
  distance over `arm_margin` (ordinary tier 3, close tier 1.5), an obstacle is 10-15 cm
  (ordinary) or 3-6 cm (close) from the witness, joints stay 10 % of their range inside
  their limits (ordinary) or start within 2-5 % of one (close), screws turn up to half a
  turn (ordinary) or a whole one (close).

Self pairs are not asked (`self_clearance` off), so a witness is not checked on them.
"""

from __future__ import annotations

import base64
import copy
import math
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import coal
import numpy as np
import pinocchio as pin

ROOT = Path(__file__).resolve().parent.parent


def example_robot_data_dir() -> Path:
    import sys

    for entry in sys.path:
        candidate = Path(entry) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if candidate.is_dir():
            return candidate
    raise RuntimeError("example-robot-data is not installed (a bench and test dependency)")


# ---------------------------------------------------------------------------------------------
# The arms, as the requests send them and as this module checks them


@dataclass(frozen=True)
class ArmKind:
    name: str
    urdf: str | None  # example-robot-data relative path; None: the catalog's DH PUMA 560
    base_link: str = ""
    tip_link: str = ""
    catalog: str | None = None  # sent as this catalog name; else inline URDF with its meshes
    reach: float = 0.85  # m, roughly: where bases are put


ARM_KINDS = {
    "ur5": ArmKind("ur5", "ur_description/urdf/ur5_robot.urdf", "base_link", "tool0", "ur5"),
    "panda": ArmKind(
        "panda", "panda_description/urdf/panda.urdf", "panda_link0", "panda_link8", "panda"
    ),
    "puma560": ArmKind("puma560", None, catalog="puma560", reach=0.86),
    "xarm7": ArmKind("xarm7", "xarm_description/urdf/xarm7.urdf", "link_base", "link7", reach=0.7),
    "z1": ArmKind("z1", "z1_description/urdf/z1.urdf", "link00", "link06", reach=0.7),
}

PAIRS = [
    ("ur5", "ur5"),
    ("panda", "panda"),
    ("panda", "ur5"),
    ("puma560", "ur5"),
    ("xarm7", "xarm7"),
    ("z1", "ur5"),
]

TOOL_OFFSET = 0.1  # m: the held part's frame past the flange, along its z
LINK_RADIUS = 0.04  # m: the gripper capsule (flange to part) and the PUMA's link capsules


def _mesh_uris(xml: str) -> list[str]:
    import re

    collisions = re.findall(r"<collision.*?</collision>", xml, flags=re.S)
    return sorted({uri for block in collisions for uri in re.findall(r'<mesh[^>]*filename="([^"]+)"', block)})


def description(kind: ArmKind) -> dict:
    """The robot's `description` as a request sends it."""
    if kind.catalog:
        return {"catalog": kind.catalog}
    path = example_robot_data_dir() / kind.urdf
    xml = path.read_text()
    share = example_robot_data_dir().parent.parent
    meshes = {}
    for uri in _mesh_uris(xml):
        assert uri.startswith("package://"), uri
        meshes[uri] = base64.b64encode((share / uri[len("package://") :]).read_bytes()).decode()
    return {
        "urdf": {
            "xml": xml,
            "base_link": kind.base_link,
            "tip_link": kind.tip_link,
            "meshes": meshes,
        }
    }


def narrowed(kind: ArmKind, arm: ArmModel, q: np.ndarray, half_range: float) -> dict:
    """The arm's description with each joint's limits at q +- half_range."""
    if kind.urdf is None:  # the catalog's DH table, sent as DH
        from solver.catalog import _PUMA560, _PUMA560_ACCELERATION, _PUMA560_VELOCITY

        links = [
            {"a": a, "alpha": alpha, "d": d, "joint_type": "revolute", "lower": float(x - half_range),
             "upper": float(x + half_range), "velocity": v, "acceleration": acc}
            for (a, alpha, d, _, _), v, acc, x in zip(_PUMA560, _PUMA560_VELOCITY, _PUMA560_ACCELERATION, q)
        ]
        return {"dh": {"convention": "standard", "links": links}}
    import xml.etree.ElementTree as ET

    out = description(ARM_KINDS[kind.name].__class__(kind.name, kind.urdf, kind.base_link, kind.tip_link, None))
    root = ET.fromstring(out["urdf"]["xml"])
    names = [arm.model.names[j] for j in range(1, arm.model.njoints)]
    for joint in root.findall("joint"):
        if joint.get("name") in names:
            x = q[names.index(joint.get("name"))]
            joint.find("limit").set("lower", repr(float(x - half_range)))
            joint.find("limit").set("upper", repr(float(x + half_range)))
    out["urdf"]["xml"] = ET.tostring(root, encoding="unicode")
    if kind.name == "panda":
        from solver.catalog import PANDA_ACCELERATION

        out["urdf"]["acceleration"] = list(PANDA_ACCELERATION)
    return out


@dataclass
class Body:
    name: str
    shape: object  # a coal collision geometry (convex)
    joint: int  # the arm model's joint it moves with
    placement: pin.SE3  # in that joint's frame
    hand: bool  # on the arm's last joint
    exact: object = None  # the shape itself (a mesh's BVH); None: `shape` is exact


def _hull(geometry):
    if isinstance(geometry, coal.BVHModelBase):
        geometry.buildConvexHull(True, "Qt")
        return geometry.convex
    return geometry


def _segment_capsule(a: np.ndarray, b: np.ndarray, radius: float) -> tuple[object, pin.SE3]:
    """A capsule from a to b (a sphere if they meet), with its placement."""
    length = float(np.linalg.norm(b - a))
    if length < 1e-9:
        return coal.Sphere(radius), pin.SE3(np.eye(3), a)
    rotation = pin.Quaternion.FromTwoVectors(np.array([0.0, 0.0, 1.0]), (b - a) / length)
    return coal.Capsule(radius, length), pin.SE3(rotation.toRotationMatrix(), (a + b) / 2)


class ArmModel:
    """One arm on its own: a pinocchio model of its chain with a 'tool' frame, its bodies, and
    the fixed transform from its base pose to the model's root."""

    def __init__(self, kind: ArmKind):
        self.kind = kind
        if kind.urdf is None:
            self._from_dh()
        else:
            self._from_urdf()
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.nq = self.model.nq
        self.data = self.model.createData()

    def _from_urdf(self) -> None:
        kind = self.kind
        path = example_robot_data_dir() / kind.urdf
        share = example_robot_data_dir().parent.parent
        full, collision, _ = pin.buildModelsFromUrdf(str(path), package_dirs=[str(share)])
        tip = full.getFrameId(kind.tip_link)
        chain = set()
        joint = full.frames[tip].parentJoint
        while joint > 0:
            chain.add(joint)
            joint = full.parents[joint]
        lock = [j for j in range(1, full.njoints) if j not in chain]
        model, geometry = pin.buildReducedModel(full, collision, lock, pin.neutral(full))
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        # the request's base pose is base_link's; the model's root may sit above it
        self.root_in_base = data.oMf[model.getFrameId(kind.base_link)].inverse()
        tip = model.getFrameId(kind.tip_link)
        tip_frame = model.frames[tip]
        self.last_joint = tip_frame.parentJoint
        self.flange = tip_frame.placement  # in the last joint's frame
        self.bodies = [
            Body(
                model.frames[g.parentFrame].name,
                _hull(g.geometry),
                g.parentJoint,
                g.placement,
                g.parentJoint == self.last_joint,
                g.geometry,
            )
            for g in geometry.geometryObjects
        ]
        self.model = model
        self._add_tool()

    def _from_dh(self) -> None:
        from solver.catalog import _PUMA560, _PUMA560_VELOCITY  # the published table: data

        model = pin.Model()
        parent, placement = 0, pin.SE3.Identity()
        self.bodies = []
        for i, (a, alpha, d, lo, hi) in enumerate(_PUMA560):
            joint = model.addJoint(
                parent,
                pin.JointModelRZ(),
                placement,
                f"joint{i + 1}",
                np.array([100.0]),
                np.array([_PUMA560_VELOCITY[i]]),
                np.array([lo]),
                np.array([hi]),
            )
            model.appendBodyToJoint(joint, pin.Inertia.Random(), pin.SE3.Identity())
            # standard DH: the next joint's frame is Tz(d) Tx(a) Rx(alpha) past this one's
            placement = pin.SE3(np.eye(3), np.array([0.0, 0.0, d])) * pin.SE3(
                pin.utils.rotate("x", alpha), np.array([a, 0.0, 0.0])
            )
            shape, where = _segment_capsule(np.zeros(3), placement.translation, LINK_RADIUS)
            self.bodies.append(Body(f"link{i + 1}", shape, joint, where, i == 5))
            parent = joint
        self.last_joint = parent
        self.flange = placement
        self.root_in_base = pin.SE3.Identity()
        self.model = model
        self._add_tool()

    def _add_tool(self) -> None:
        tool = self.flange * pin.SE3(np.eye(3), np.array([0.0, 0.0, TOOL_OFFSET]))
        self.tool_frame = self.model.addFrame(
            pin.Frame("tool", self.last_joint, 0, tool, pin.FrameType.OP_FRAME)
        )
        shape, where = _segment_capsule(self.flange.translation, tool.translation, LINK_RADIUS)
        self.bodies.append(Body("gripper", shape, self.last_joint, where, True))

    def with_own_data(self) -> ArmModel:
        """The same model and bodies with data of its own (two arms of one kind)."""
        arm = copy.copy(self)
        arm.data = self.model.createData()
        return arm

    def update(self, q: np.ndarray) -> None:
        pin.forwardKinematics(self.model, self.data, q)
        pin.updateFramePlacement(self.model, self.data, self.tool_frame)

    def tool(self, base: pin.SE3) -> pin.SE3:
        return base * self.root_in_base * self.data.oMf[self.tool_frame]

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """The tool's body Jacobian (in its own frame), after update(q)."""
        pin.computeJointJacobians(self.model, self.data, q)
        return pin.getFrameJacobian(self.model, self.data, self.tool_frame, pin.LOCAL)

    def body_poses(self, base: pin.SE3) -> list[coal.Transform3s]:
        world = base * self.root_in_base
        out = []
        for body in self.bodies:
            m = world * self.data.oMi[body.joint] * body.placement
            out.append(coal.Transform3s(m.rotation, m.translation))
        return out


@cache
def arm_model(name: str) -> ArmModel:
    return ArmModel(ARM_KINDS[name])


def _distance(shape_a, pose_a, shape_b, pose_b) -> float:
    request, result = coal.DistanceRequest(), coal.DistanceResult()
    return coal.distance(shape_a, pose_a, shape_b, pose_b, request, result)


@dataclass
class Obstacle:
    center: np.ndarray
    radius: float

    def schema(self) -> dict:
        x, y, z = (float(v) for v in self.center)
        return {"type": "sphere", "center": {"x": x, "y": y, "z": z}, "radius": self.radius}


@dataclass
class Wall:
    center: np.ndarray
    size: np.ndarray

    def schema(self) -> dict:
        x, y, z = (float(v) for v in self.center)
        sx, sy, sz = (float(v) for v in self.size)
        return {
            "type": "box",
            "pose": {"position": {"x": x, "y": y, "z": z}},
            "size": {"x": sx, "y": sy, "z": sz},
        }

    def shape(self):
        return coal.Box(*self.size), coal.Transform3s(np.eye(3), self.center)


class Pair:
    """Two arms and their bases: forward kinematics, T_R, J_R and distances on the hulls."""

    def __init__(self, first: str, second: str, distance: float, lateral: float = 0.0):
        self.names = (first, second)
        self.arms = (arm_model(first).with_own_data(), arm_model(second).with_own_data())
        self.bases = (
            pin.SE3.Identity(),
            pin.SE3(pin.utils.rotate("z", math.pi), np.array([distance, lateral, 0.0])),
        )
        self.split = self.arms[0].nq
        self.lower = np.concatenate([a.lower for a in self.arms])
        self.upper = np.concatenate([a.upper for a in self.arms])

    def parts(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return q[: self.split], q[self.split :]

    def update(self, q: np.ndarray) -> None:
        for arm, qi in zip(self.arms, self.parts(q)):
            arm.update(qi)

    def tools(self, q: np.ndarray) -> tuple[pin.SE3, pin.SE3]:
        self.update(q)
        return tuple(arm.tool(base) for arm, base in zip(self.arms, self.bases))

    def relative(self, q: np.ndarray) -> pin.SE3:
        t1, t2 = self.tools(q)
        return t1.inverse() * t2

    def relative_jacobian(self, q: np.ndarray) -> tuple[pin.SE3, np.ndarray]:
        """T_R and its body Jacobian: [-Ad(T_R^-1) J1, J2] (J_i each tool's body Jacobian)."""
        t1, t2 = self.tools(q)
        T_R = t1.inverse() * t2
        q1, q2 = self.parts(q)
        J1, J2 = self.arms[0].jacobian(q1), self.arms[1].jacobian(q2)
        return T_R, np.hstack([-T_R.inverse().action @ J1, J2])

    def arm_distance(self, q: np.ndarray) -> float:
        """The least distance between the arms' bodies, the two hands' pairs excepted."""
        self.update(q)
        poses = [arm.body_poses(base) for arm, base in zip(self.arms, self.bases)]
        best = math.inf
        for a, pa in zip(self.arms[0].bodies, poses[0]):
            for b, pb in zip(self.arms[1].bodies, poses[1]):
                if a.hand and b.hand:
                    continue
                best = min(best, _distance(a.shape, pa, b.shape, pb))
        return best

    def obstacle_distance(self, q: np.ndarray, shape, pose, exact: bool = False) -> float:
        """The least distance from the arms' bodies to an obstacle (hulls; `exact`: the
        meshes themselves)."""
        return min(d for _, d in self.obstacle_distances(q, shape, pose, exact))

    def obstacle_distances(self, q: np.ndarray, shape, pose, exact: bool = False):
        """(arm index, link name) and its distance to an obstacle, every body."""
        self.update(q)
        out = []
        for index, (arm, base) in enumerate(zip(self.arms, self.bases)):
            for body, p in zip(arm.bodies, arm.body_poses(base)):
                geometry = body.exact if exact and body.exact is not None else body.shape
                out.append(((index, body.name), _distance(geometry, p, shape, pose)))
        return out

    def limit_margin(self, q: np.ndarray) -> float:
        """The least distance to a position limit, as a fraction of that joint's range."""
        span = self.upper - self.lower
        return float(np.min(np.minimum(q - self.lower, self.upper - q) / span))

    def workcell(
        self, obstacles=(), arm_link_radius: float = LINK_RADIUS, limits_about=None, half_range: float = 0.0
    ) -> dict:
        """The request's workcell; `limits_about` (a configuration): every joint's limits
        narrowed to it +- half_range (the arms then sent as URDF or DH of their own)."""
        robots = []
        for index, (name, kind_name, base) in enumerate(zip(("left", "right"), self.names, self.bases)):
            kind = ARM_KINDS[kind_name]
            arm_description = description(kind)
            if limits_about is not None:
                q = self.parts(np.asarray(limits_about))[index]
                arm_description = narrowed(kind, self.arms[index], q, half_range)
            quaternion = pin.Quaternion(base.rotation)
            x, y, z = (float(v) for v in base.translation)
            robots.append(
                {
                    "name": name,
                    "description": arm_description,
                    "base": {
                        "position": {"x": x, "y": y, "z": z},
                        "orientation": {
                            "x": float(quaternion.x),
                            "y": float(quaternion.y),
                            "z": float(quaternion.z),
                            "w": float(quaternion.w),
                        },
                    },
                    "tool": {"position": {"z": TOOL_OFFSET}},
                    "link_radius": arm_link_radius,
                }
            )
        out: dict = {"robots": robots}
        if obstacles:
            out["obstacles"] = [o.schema() for o in obstacles]
        return out


# ---------------------------------------------------------------------------------------------
# Inverse kinematics and the witness


def _solve(J: np.ndarray, error: np.ndarray, damping: float = 1e-8) -> np.ndarray:
    return J.T @ np.linalg.solve(J @ J.T + damping * np.eye(J.shape[0]), error)


def tool_ik(
    arm: ArmModel, base: pin.SE3, target: pin.SE3, seed: np.ndarray, margin: float
) -> np.ndarray | None:
    """A configuration putting the arm's tool at `target` (world), `margin` of each range
    inside the limits, by damped Newton steps from `seed`; None if it does not converge."""
    lo = arm.lower + margin * (arm.upper - arm.lower)
    hi = arm.upper - margin * (arm.upper - arm.lower)
    q = np.clip(seed, lo, hi)
    for _ in range(200):
        arm.update(q)
        error = pin.log6(arm.tool(base).inverse() * target).vector
        if np.linalg.norm(error) < 1e-10:
            return q
        step = _solve(arm.jacobian(q), error, 1e-6)
        scale = min(1.0, 0.3 / max(np.max(np.abs(step)), 1e-12))
        q = np.clip(q + scale * step, lo, hi)
    return None


def relative_newton(pair: Pair, q: np.ndarray, target: pin.SE3) -> np.ndarray | None:
    """q moved least (minimum-norm Newton steps on J_R) to T_R = target; None if it fails."""
    for _ in range(30):
        T_R, J = pair.relative_jacobian(q)
        error = pin.log6(T_R.inverse() * target).vector
        if np.linalg.norm(error) < 1e-11:
            return q
        q = q + _solve(J, error)
    return None


def leg_poses(start: pin.SE3, end: pin.SE3, step: float = 0.005, turn: float = 0.02):
    """A move leg's relative poses (R0 exp(f w), p0 + f d, as the move's reference), dense."""
    w = pin.log3(start.rotation.T @ end.rotation)
    d = end.translation - start.translation
    count = max(2, int(math.ceil(max(np.linalg.norm(d) / step, np.linalg.norm(w) / turn))))
    for f in np.linspace(0.0, 1.0, count + 1)[1:]:
        yield pin.SE3(start.rotation @ pin.exp3(f * w), start.translation + f * d)


def screw_poses(start: pin.SE3, axis, point, pitch: float, turns: float, turn: float = 0.02):
    """A screw's relative poses (H(theta) T_start: right-handed about `axis` through `point`
    in tool 1's frame, advancing pitch per turn), dense."""
    axis, point = np.asarray(axis, float), np.asarray(point, float)
    total = 2 * math.pi * turns
    count = max(2, int(math.ceil(abs(total) / turn)))
    lead = pitch / (2 * math.pi)
    for theta in np.linspace(0.0, total, count + 1)[1:]:
        R = pin.exp3(theta * axis)
        yield pin.SE3(
            R @ start.rotation,
            point + R @ (start.translation - point) + lead * theta * axis,
        )


@dataclass
class Witness:
    path: list[np.ndarray] = field(default_factory=list)
    least_arm_distance: float = math.inf
    least_margin: float = math.inf


def follow(pair: Pair, q: np.ndarray, poses, witness: Witness, margin: float) -> bool:
    """Extend the witness along `poses`: each reached by relative_newton from the last, within
    `margin` of the limits and with no arm pair touching; False where it cannot."""
    for target in poses:
        q_next = relative_newton(pair, q, target)
        if q_next is None or np.max(np.abs(q_next - q)) > 0.2:
            return False
        q = q_next
        if pair.limit_margin(q) < margin:
            return False
        distance = pair.arm_distance(q)
        if distance <= 0.0:
            return False
        witness.path.append(q)
        witness.least_arm_distance = min(witness.least_arm_distance, distance)
        witness.least_margin = min(witness.least_margin, pair.limit_margin(q))
    return True


# ---------------------------------------------------------------------------------------------
# Cells


@dataclass
class Tier:
    name: str
    arm_margin: float  # the witness's least arm distance over the clearance asked
    obstacle_gap: tuple[float, float]  # the obstacle's distance from the witness, m
    limit_margin: float  # the witness stays this fraction of a range inside the limits
    start_near_limit: tuple[float, float] | None  # one joint starts within this fraction
    turns: tuple[float, float]
    least_arm_distance: float  # m: the witness keeps the arms at least this far apart


TIERS = {
    "ordinary": Tier("ordinary", 3.0, (0.10, 0.15), 0.10, None, (0.15, 0.5), 0.06),
    "close": Tier("close", 1.5, (0.03, 0.06), 0.01, (0.02, 0.05), (0.5, 1.0), 0.0),
}

TASKS = ("approach", "move", "screw", "obstacle")


@dataclass
class Cell:
    pair: tuple[str, str]
    tier: str
    task: str
    seed: int
    request: dict  # without mode
    expected: str = "succeeded"  # or the failure kind (infeasible on purpose)
    cause: str | None = None  # the failure cause expected, where one is
    witness: Witness | None = None
    note: str = ""

    @property
    def label(self) -> str:
        return f"{self.pair[0]}+{self.pair[1]}/{self.tier}/{self.task}/{self.seed}"


def _pose_dict(T: pin.SE3) -> dict:
    q = pin.Quaternion(T.rotation)
    x, y, z = (float(v) for v in T.translation)
    return {
        "position": {"x": x, "y": y, "z": z},
        "orientation": {"x": float(q.x), "y": float(q.y), "z": float(q.z), "w": float(q.w)},
    }


def _facing(rng: np.random.Generator, tilt: float) -> np.ndarray:
    """A rotation whose z points along +x pitched down 0-60 degrees, tilted up to `tilt` rad,
    turned about z at random."""
    base = pin.utils.rotate("y", math.pi / 2 + rng.uniform(0.0, math.pi / 3))
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return pin.exp3(rng.uniform(0, tilt) * axis) @ base @ pin.utils.rotate(
        "z", rng.uniform(-math.pi, math.pi)
    )


def _ik_from_seeds(rng, arm: ArmModel, base: pin.SE3, target: pin.SE3, margin: float, tries: int = 4):
    span = arm.upper - arm.lower
    for _ in range(tries):
        seed = rng.uniform(arm.lower + 0.25 * span, arm.upper - 0.25 * span)
        q = tool_ik(arm, base, target, seed, margin)
        if q is not None:
            return q
    return None


def _start(pair: Pair, rng: np.random.Generator, tier: Tier, gap: float) -> np.ndarray | None:
    """Arm 1's tool in front of it, arm 2's facing it `gap` along tool 1's z, both by IK."""
    a1, a2 = pair.arms
    reach = (a1.kind.reach + a2.kind.reach) / 2
    distance = pair.bases[1].translation[0]
    for _ in range(20):
        center = np.array(
            [distance / 2 + rng.uniform(-0.1, 0.1), rng.uniform(-0.2, 0.2), rng.uniform(0.15, 0.5)]
        )
        center[2] = min(center[2], 0.6 * reach)
        R1 = _facing(rng, 0.4)
        t1 = pin.SE3(R1, center - R1[:, 2] * gap / 2)
        flip = pin.utils.rotate("x", math.pi) @ pin.utils.rotate("z", rng.uniform(-math.pi, math.pi))
        lean = pin.exp3(rng.normal(size=3) * 0.15)
        shift = np.array([*rng.uniform(-0.05, 0.05, 2), gap])
        t2 = t1 * pin.SE3(lean @ flip, shift)
        margin = tier.limit_margin + 0.01
        q1 = _ik_from_seeds(rng, a1, pair.bases[0], t1, margin)
        if q1 is None:
            continue
        q2 = _ik_from_seeds(rng, a2, pair.bases[1], t2, margin)
        if q2 is None:
            continue
        q = np.concatenate([q1, q2])
        if tier.start_near_limit is not None:
            # one joint of arm 1 moved near a limit; arm 2 follows by IK to keep T_R
            j = int(rng.integers(a1.nq))
            span = a1.upper[j] - a1.lower[j]
            fraction = rng.uniform(*tier.start_near_limit)
            q1 = q1.copy()
            q1[j] = a1.lower[j] + fraction * span if rng.random() < 0.5 else a1.upper[j] - fraction * span
            a1.update(q1)
            t1 = a1.tool(pair.bases[0])
            q2 = tool_ik(a2, pair.bases[1], t1 * pin.SE3(lean @ flip, shift), q2, tier.limit_margin)
            if q2 is None:
                continue
            q = np.concatenate([q1, q2])
        if pair.limit_margin(q) < tier.limit_margin or pair.arm_distance(q) < max(tier.least_arm_distance, 0.01):
            continue
        return q
    return None


def _pairs_distance(rng: np.random.Generator, first: str, second: str) -> tuple[float, float]:
    reach = (ARM_KINDS[first].reach + ARM_KINDS[second].reach) / 2
    return rng.uniform(0.9, 1.4) * reach, rng.uniform(-0.15, 0.15)


def _request(pair: Pair, q0: np.ndarray, tasks: list[dict], secondary: dict, obstacles=()) -> dict:
    return {
        "workcell": pair.workcell(obstacles),
        "start": [float(v) for v in q0],
        "tasks": tasks,
        "secondary": secondary,
    }


def _secondary(tier: Tier, witness: Witness) -> dict:
    clearance = witness.least_arm_distance / tier.arm_margin
    return {"joint_limit_avoidance": True, "arm_clearance": round(min(clearance, 0.2), 4)}


def _place_obstacle(pair: Pair, witness: Witness, rng: np.random.Generator, gap: tuple[float, float]):
    """A sphere at a drawn distance in `gap` from every body along the witness: drawn beside
    a body at a witness point, then moved along the direction that sets its distance."""
    radius = 0.05
    low, high = gap
    for _ in range(10):
        k = int(rng.integers(len(witness.path)))
        q = witness.path[k]
        arm = int(rng.integers(2))
        pair.update(q)
        poses = pair.arms[arm].body_poses(pair.bases[arm])
        index = int(rng.integers(len(poses)))
        anchor = poses[index].getTranslation()
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        center = anchor + direction * (radius + 0.15)
        want = rng.uniform(low, high)
        sphere = coal.Sphere(radius)
        for _ in range(6):
            pose = coal.Transform3s(np.eye(3), center)
            least = min(pair.obstacle_distance(qw, sphere, pose) for qw in witness.path[::3])
            if abs(least - want) < 0.004:
                break
            center = center + direction * (want - least)
        least = min(pair.obstacle_distance(qw, sphere, coal.Transform3s(np.eye(3), center)) for qw in witness.path)
        if low <= least <= high and center[2] > -0.5:
            return Obstacle(center, radius), least
    return None, None


def feasible_cell(first: str, second: str, tier_name: str, task: str, seed: int) -> Cell | None:
    """One feasible-by-construction cell, or None when this seed finds no witness."""
    tier = TIERS[tier_name]
    rng = np.random.default_rng([seed, TASKS.index(task), list(TIERS).index(tier_name), PAIRS.index((first, second))])
    for _ in range(30):
        distance, lateral = _pairs_distance(rng, first, second)
        pair = Pair(first, second, distance, lateral)
        q0 = _start(pair, rng, tier, rng.uniform(0.15, 0.3))
        if q0 is None:
            continue
        T0 = pair.relative(q0)
        witness = Witness([q0], pair.arm_distance(q0), pair.limit_margin(q0))
        if task == "screw":
            gap = rng.uniform(0.02, 0.06)
            mate = pin.SE3(pin.utils.rotate("x", math.pi) @ pin.utils.rotate("z", rng.uniform(-1, 1)), np.array([0.0, 0.0, gap]))
            turns = float(rng.uniform(*tier.turns)) * (1 if rng.random() < 0.5 else -1)
            pitch = 0.0015
            axis, point = (0.0, 0.0, -1.0), (0.0, 0.0, 0.0)
            if not follow(pair, q0, leg_poses(T0, mate), witness, tier.limit_margin):
                continue
            if not follow(pair, witness.path[-1], screw_poses(mate, axis, point, pitch, turns), witness, tier.limit_margin):
                continue
            tasks = [
                {"type": "approach", "target": _pose_dict(mate)},
                {"type": "screw", "axis": dict(zip("xyz", axis)), "point": dict(zip("xyz", point)), "pitch": pitch, "turns": turns},
            ]
        else:
            # closer along tool 1's z (to 4 cm at least), sideways and turned a little
            closer = rng.uniform(0.05, max(0.06, T0.translation[2] - 0.04))
            delta = np.array([*rng.uniform(-0.08, 0.08, 2), -closer])
            goal = pin.SE3(pin.exp3(rng.normal(size=3) * 0.25) @ T0.rotation, T0.translation + delta)
            if task == "move":
                middle = pin.SE3(
                    T0.rotation @ pin.exp3(0.5 * pin.log3(T0.rotation.T @ goal.rotation)),
                    (T0.translation + goal.translation) / 2 + rng.normal(size=3) * 0.03,
                )
                if not follow(pair, q0, leg_poses(T0, middle), witness, tier.limit_margin):
                    continue
                if not follow(pair, witness.path[-1], leg_poses(middle, goal), witness, tier.limit_margin):
                    continue
                tasks = [{"type": "move", "waypoints": [_pose_dict(middle), _pose_dict(goal)]}]
            else:
                if not follow(pair, q0, leg_poses(T0, goal), witness, tier.limit_margin):
                    continue
                tasks = [{"type": "approach", "target": _pose_dict(goal)}]
        if witness.least_arm_distance < max(tier.least_arm_distance, 0.005):
            continue
        secondary = _secondary(tier, witness)
        obstacles = []
        note = f"arms {witness.least_arm_distance * 100:.1f} cm, limits {witness.least_margin:.1%}"
        if task == "obstacle":
            obstacle, least = _place_obstacle(pair, witness, rng, tier.obstacle_gap)
            if obstacle is None:
                continue
            obstacles = [obstacle]
            secondary["obstacle_avoidance"] = True
            note += f", obstacle {least * 100:.1f} cm"
        request = _request(pair, q0, tasks, secondary, obstacles)
        return Cell((first, second), tier_name, task, seed, request, witness=witness, note=note)
    return None


# ---------------------------------------------------------------------------------------------
# Cells infeasible on purpose: each built from a feasible approach cell, with its cause


INFEASIBLE = ("start_collision", "start_limits", "reach", "joint_limits", "obstacle")


def infeasible_cell(first: str, second: str, cause: str, seed: int) -> Cell | None:
    base = feasible_cell(first, second, "ordinary", "approach", 1000 + seed)
    if base is None:
        return None
    request = base.request
    distance = request["workcell"]["robots"][1]["base"]["position"]["x"]
    pair = Pair(first, second, distance, request["workcell"]["robots"][1]["base"]["position"]["y"])
    q0 = np.array(request["start"])
    if cause == "start_collision":
        # a sphere through arm 1's third body at the start
        pair.update(q0)
        poses = pair.arms[0].body_poses(pair.bases[0])
        center = poses[min(3, len(poses) - 2)].getTranslation()
        request["workcell"]["obstacles"] = [Obstacle(center, 0.03).schema()]
        return Cell(base.pair, "infeasible", cause, seed, request, "start_collision", note="obstacle through a link")
    if cause == "start_limits":
        # arm 1's first joint 0.3 rad past its upper limit, and a sphere where arm 1's tool is
        # once that joint is back on its limit: hqp's recovery (that joint alone, back to its
        # limit) is blocked. pinv has no hard limits: its answer says they are crossed.
        q = q0.copy()
        q[0] = pair.upper[0] + 0.3
        on_limit = q.copy()
        on_limit[0] = pair.upper[0]
        t1, _ = pair.tools(on_limit)
        sphere = Obstacle(t1.translation.copy(), 0.04)
        shape, pose = coal.Sphere(sphere.radius), coal.Transform3s(np.eye(3), sphere.center)
        if pair.obstacle_distance(q, shape, pose) < 0.02 or pair.arm_distance(q) < 0.02:
            return None
        request["start"] = [float(v) for v in q]
        request["workcell"]["obstacles"] = [sphere.schema()]
        return Cell(base.pair, "infeasible", cause, seed, request, "start_limits", note="recovery blocked")
    if cause == "reach":
        target = base.request["tasks"][0]["target"]
        target["position"] = {"x": 0.0, "y": 0.0, "z": 4.0}
        return Cell(base.pair, "infeasible", cause, seed, request, "unreachable", "reach", note="T_R 4 m")
    if cause == "joint_limits":
        # every joint held within 0.1 rad of its start (the arms sent with those limits), and
        # a half-turn screw: T_R's rotation is at most the sum of the joints' rotations (the
        # angle of a product of rotations is at most the sum of theirs), 2.4 rad or less < pi
        request["workcell"] = pair.workcell(limits_about=q0, half_range=0.1)
        request["tasks"] = [
            {"type": "screw", "axis": {"x": 0, "y": 0, "z": 1}, "pitch": 0.0, "turns": 0.5}
        ]
        return Cell(base.pair, "infeasible", cause, seed, request, "joint_limits", "joint_limits", note="joints +-0.1 rad, half a turn")
    if cause == "obstacle":
        # a wall between the bases, past both tools at the start; the target brings them 3 cm apart
        pair.update(q0)
        t1, t2 = pair.tools(q0)
        middle = (t1.translation + t2.translation) / 2
        wall = Wall(np.array([middle[0], 0.0, 0.5]), np.array([0.01, 4.0, 3.0]))
        shape, pose = wall.shape()
        if pair.obstacle_distance(q0, shape, pose) <= 0.02:
            return None
        request["workcell"]["obstacles"] = [wall.schema()]
        request["secondary"]["obstacle_avoidance"] = True
        request["tasks"] = [
            {"type": "approach", "target": _pose_dict(pin.SE3(pin.utils.rotate("x", math.pi), np.array([0.0, 0.0, 0.03])))}
        ]
        return Cell(base.pair, "infeasible", cause, seed, request, "unreachable", "clearance", note="a wall between the tools")
    raise ValueError(cause)
