"""What the viewer draws (POST /v1/scene): the robots as URDF documents with their joints
mapped to the trajectory's, the obstacles and held parts, the commanded paths, and marks
where the trajectory comes closest to a body or a joint limit.

A URDF robot keeps its own document, reduced to what the planner models (solver.urdf's
chain with the links fixed to it); a DH arm's is written here from its chain. The page
places base_link at the robot's base and sets the joints, so its drawing is the model's."""

from __future__ import annotations

import base64
import math
from pathlib import PurePosixPath
from xml.etree.ElementTree import Element, ParseError, SubElement, register_namespace, tostring

import numpy as np
import pinocchio as pin
from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring

import schemas
from schemas.scene import (
    MeshFormat,
    PairKind,
    Scene,
    SceneApproach,
    SceneCapsule,
    SceneJoint,
    SceneLimitMark,
    SceneMesh,
    ScenePath,
    SceneRequest,
    SceneRobot,
    SceneTool,
    SceneTrajectory,
)

from .admission import PlanLimits, prepare
from .catalog import CATALOG, model_urdf
from .chain import Chain
from .clearance import Clearance
from .convert import pose_from_se3
from .deliver import commanded_path
from .errors import NO_DEADLINE, Deadline, InvalidInput
from .jacobians import KinematicState
from .plan import task_specs, workcell_clearance
from .urdf import reduced_urdf
from .verify import CommandedCarry, CommandedGoal, CommandedMove, CommandedScrew
from .workcell import SHARED, Workcell

PAIR_KINDS: tuple[PairKind, PairKind, PairKind] = ("obstacle", "arm", "self")  # clearance's
NEAR_LIMIT = 0.05  # a joint within 5% of its range of a limit is marked
MAX_TOOL_PATH = 2000  # drawn positions per tool
CLOSEST_PROBES = 400  # samples measured for the closest approach before the window around it
PATH_SAMPLES = 24  # drawn points per move piece (fewer on a long move: see MAX_PATH_POINTS)
MAX_PATH_POINTS = 20_000  # drawn commanded points in all
SCREW_SAMPLES = 48  # drawn points per screw turn
AXES_EVERY = 4  # an orientation frame every this many drawn points


def _mesh_format(uri: str) -> MeshFormat:
    suffix = PurePosixPath(uri.split("?")[0]).suffix.lower().lstrip(".")
    return "obj" if suffix == "obj" else "dae" if suffix == "dae" else "stl"


def _mesh_uris(document: Element) -> list[str]:
    return [
        mesh.get("filename", "")
        for collision in document.iter("collision")
        for mesh in collision.iter("mesh")
        if mesh.get("filename")
    ]


def _catalog_meshes(document: Element) -> dict[str, SceneMesh]:
    """A catalog URDF's meshes, served by GET /viewer/meshes/ from solver/models."""
    return {
        uri: SceneMesh(
            url="viewer/meshes/" + uri.removeprefix("package://"), format=_mesh_format(uri)
        )
        for uri in _mesh_uris(document)
    }


def _inline_meshes(document: Element, meshes: dict[str, str]) -> dict[str, SceneMesh]:
    """A request's own meshes (base64, by their URI) as data: URLs; a DAE without its images
    (`_without_images`), one that cannot be read so not drawn."""
    drawn = {}
    for uri in _mesh_uris(document):
        if uri not in meshes:
            continue
        data, form = meshes[uri], _mesh_format(uri)
        if form == "dae":
            cleaned = _without_images(base64.b64decode(data))
            if cleaned is None:
                continue
            data = base64.b64encode(cleaned).decode()
        drawn[uri] = SceneMesh(url="data:application/octet-stream;base64," + data, format=form)
    return drawn


def _without_images(dae: bytes) -> bytes | None:
    """A COLLADA document without its images (textures): an image's URL would have the
    viewer fetch from wherever it points, and the viewer draws shapes only. None for a
    document defusedxml refuses (a DTD, an entity) or cannot parse."""
    try:
        root = fromstring(dae, forbid_dtd=True)
    except (ParseError, DefusedXmlException, ValueError):
        return None
    namespace = root.tag[1:].partition("}")[0] if root.tag.startswith("{") else ""
    for parent in list(root.iter()):
        for child in list(parent):
            if child.tag.rpartition("}")[2] in ("library_images", "image"):
                parent.remove(child)
    register_namespace("", namespace)  # written back unprefixed, as the viewer's loader reads it
    return tostring(root, encoding="utf-8", xml_declaration=True)


def _origin(parent: Element, placement: pin.SE3) -> None:
    xyz = " ".join(f"{v:.17g}" for v in placement.translation)
    rpy = " ".join(f"{v:.17g}" for v in pin.rpy.matrixToRpy(placement.rotation))
    SubElement(parent, "origin", xyz=xyz, rpy=rpy)


def dh_urdf(chain: Chain, name: str) -> str:
    """A URDF of a chain with no document of its own (a DH arm): links base, link1..n and
    flange (the tip), the chain's joints with their placements, axes and limits."""
    robot = Element("robot", name=name)
    SubElement(robot, "link", name="base")
    parent = "base"
    for joint in chain.joints:
        SubElement(robot, "link", name=joint.link)
        kind = (
            joint.kind if math.isfinite(joint.lower) or joint.kind == "prismatic" else "continuous"
        )
        element = SubElement(robot, "joint", name=joint.name, type=kind)
        _origin(element, joint.placement)
        SubElement(element, "parent", link=parent)
        SubElement(element, "child", link=joint.link)
        SubElement(element, "axis", xyz=" ".join(f"{v:.17g}" for v in joint.axis))
        if kind != "continuous":
            SubElement(
                element,
                "limit",
                lower=f"{joint.lower:.17g}",
                upper=f"{joint.upper:.17g}",
                velocity=f"{joint.velocity:.17g}",
                effort="0",
            )
        parent = joint.link
    SubElement(robot, "link", name="flange")
    tip = SubElement(robot, "joint", name="flange_fixed", type="fixed")
    _origin(tip, chain.tip)
    SubElement(tip, "parent", link=parent)
    SubElement(tip, "child", link="flange")
    return tostring(robot, encoding="unicode")


def _capsules(workcell: Workcell, arm: int, links: list[str]) -> list[SceneCapsule]:
    return [
        SceneCapsule(link=links[c.link], a=c.a.tolist(), b=c.b.tolist(), radius=c.radius)
        for c in workcell.capsules
        if c.arm == arm
    ]


def _tool(workcell: Workcell, arm: int, tip_link: str, tool: schemas.Tool) -> SceneTool:
    return SceneTool(
        arm=arm,
        name=workcell.arms[arm].name,
        tip_link=tip_link,
        pose=pose_from_se3(workcell.arms[arm].tool),
        parts=[shape.model_dump() for shape in tool.geometry],
    )


def _joints(workcell: Workcell, indices: list[int], urdf_names: list[str]) -> list[SceneJoint]:
    return [
        SceneJoint(name=workcell.joint_names[k], index=k, urdf_joint=urdf_name)
        for k, urdf_name in zip(indices, urdf_names)
    ]


def _robot(robot: schemas.Robot, workcell: Workcell, arm: int, limits: PlanLimits) -> SceneRobot:
    """One robot of a two-robot workcell, as its own URDF."""
    chain = workcell.arms[arm].chain
    description = robot.description
    meshes: dict[str, SceneMesh] = {}
    source = (
        CATALOG[description.catalog].urdf
        if isinstance(description, schemas.CatalogDescription)
        else None
    )
    if isinstance(description, schemas.DHDescription) or (
        isinstance(description, schemas.CatalogDescription) and source is None
    ):
        urdf, base_link, tip_link = dh_urdf(chain, workcell.arms[arm].name), "base", "flange"
    else:
        if source is not None:
            filename, base_link, tip_link = source
            xml, inline = model_urdf(filename), None
        else:
            assert isinstance(description, schemas.URDFDescription)
            xml, base_link, tip_link = (
                description.urdf.xml,
                description.urdf.base_link,
                description.urdf.tip_link,
            )
            inline = description.urdf.meshes
        document = reduced_urdf(xml, base_link, tip_link, limits.urdf, fixed_subtrees=True)
        meshes = _catalog_meshes(document) if inline is None else _inline_meshes(document, inline)
        urdf = tostring(document, encoding="unicode")
    urdf_geometry = bool(workcell.arms[arm].geometry)
    links = [joint.link for joint in chain.joints]
    columns = range(workcell.arm_slices[arm].start, workcell.arm_slices[arm].stop)
    return SceneRobot(
        name=workcell.arms[arm].name,
        urdf=urdf,
        base_link=base_link,
        base=pose_from_se3(workcell.arms[arm].base),
        joints=_joints(workcell, list(columns), [joint.name for joint in chain.joints]),
        geometry="urdf" if urdf_geometry else "capsules",
        capsules=[] if urdf_geometry else _capsules(workcell, arm, links),
        meshes=meshes if urdf_geometry else {},
        tools=[_tool(workcell, arm, tip_link, robot.tool)],
    )


def _shared_robot(model: schemas.SharedModel, workcell: Workcell) -> SceneRobot:
    """One model with two tips: its own URDF as sent, drawn with the capsules."""
    shared_links = [joint.link for joint in workcell.shared]
    capsules = _capsules(workcell, SHARED, shared_links)
    joints = _joints(
        workcell, list(range(workcell.shared_slice.stop)), [j.name for j in workcell.shared]
    )
    for arm in (0, 1):
        chain = workcell.arms[arm].chain
        capsules += _capsules(workcell, arm, [joint.link for joint in chain.joints])
        columns = range(workcell.arm_slices[arm].start, workcell.arm_slices[arm].stop)
        joints += _joints(workcell, list(columns), [joint.name for joint in chain.joints])
    return SceneRobot(
        name="model",
        urdf=model.description.urdf.xml,
        base_link=model.description.urdf.base_link,
        base=pose_from_se3(workcell.shared_base),
        joints=joints,
        geometry="capsules",
        capsules=capsules,
        meshes={},
        tools=[_tool(workcell, k, arm.tip_link, arm.tool) for k, arm in enumerate(model.arms)],
    )


def _positions(
    trajectory: SceneTrajectory, workcell: Workcell, tasks: int
) -> tuple[np.ndarray, np.ndarray]:
    """The trajectory's samples as arrays, checked against the workcell and the request's
    tasks (a segment per task, and a recovery before them; 422s name the field)."""
    if len(trajectory.segments) > tasks + 1:
        raise InvalidInput(
            ("trajectory", "segments"),
            f"more segments than the request's {tasks} tasks and a recovery",
        )
    if trajectory.joint_names != workcell.joint_names:
        raise InvalidInput(
            ("trajectory", "joint_names"),
            f"expected this workcell's joints {workcell.joint_names}",
        )
    dof = workcell.dof
    for k, point in enumerate(trajectory.points):
        if len(point.positions) != dof:
            raise InvalidInput(("trajectory", "points", k, "positions"), f"expected {dof} values")
    times = np.array([p.time_from_start for p in trajectory.points])
    if np.any(np.diff(times) < 0.0):
        raise InvalidInput(("trajectory", "points"), "time_from_start must not decrease")
    for k, segment in enumerate(trajectory.segments):
        if not segment.start_index <= segment.end_index < len(times):
            raise InvalidInput(
                ("trajectory", "segments", k), "start_index..end_index must lie in points"
            )
    return times, np.array([p.positions for p in trajectory.points])


def _path_frames(rotations: np.ndarray) -> list[list[list[float]]]:
    return [R.T.tolist() for R in rotations[::AXES_EVERY]]  # rows: the x, y, z axes


def sample_commanded(commanded, budget: int = 2000) -> tuple[np.ndarray, np.ndarray]:
    """Poses along a commanded path, to draw: (positions n x 3, rotations n x 3 x 3), about
    `budget` of them at most (at least two per move piece)."""
    if isinstance(commanded, CommandedCarry):
        commanded = commanded.path
    if isinstance(commanded, CommandedGoal):
        return commanded.end.translation[None], commanded.end.rotation[None]
    if isinstance(commanded, CommandedScrew):
        count = max(2, int(abs(commanded.total) / (2 * math.pi) * SCREW_SAMPLES) + 2)
        count = min(count, max(budget, 2))
        poses = [commanded.pose(theta) for theta in np.linspace(0.0, commanded.total, count)]
        return np.array([T.translation for T in poses]), np.array([T.rotation for T in poses])
    assert isinstance(commanded, CommandedMove)
    positions, rotations = [], []
    per_piece = max(2, min(PATH_SAMPLES, budget // max(len(commanded.pieces), 1)))
    for start, step, rotation, axis, angle in commanded.pieces:
        for s in np.linspace(0.0, 1.0, per_piece):
            positions.append(start + s * step)
            turn = np.eye(3) if axis is None else pin.AngleAxis(s * angle, axis).matrix()
            rotations.append(rotation @ turn)
    return np.array(positions), np.array(rotations)


def _commanded(
    request: schemas.PlanRequest,
    workcell: Workcell,
    trajectory: SceneTrajectory,
    positions: np.ndarray,
) -> list[ScenePath]:
    specs = task_specs(request)
    paths = []
    budget = MAX_PATH_POINTS // max(len(trajectory.segments), 1)
    for index, segment in enumerate(trajectory.segments):
        if not 0 <= segment.task < len(specs):
            continue
        state = KinematicState(workcell, positions[segment.start_index])
        commanded = commanded_path(specs[segment.task], state)
        points, rotations = sample_commanded(commanded, budget)
        carry = isinstance(commanded, CommandedCarry)
        if isinstance(commanded, CommandedGoal):  # the way there is free: start to goal
            start = state.relative_pose
            points = np.vstack([start.translation, points])
            rotations = np.concatenate([start.rotation[None], rotations])
        paths.append(
            ScenePath(
                segment=index,
                task=segment.task,
                type=segment.type,
                frame="world" if carry else "tool1",
                positions=points.tolist(),
                axes=_path_frames(rotations),
            )
        )
    return paths


def _tool_paths(workcell: Workcell, positions: np.ndarray) -> list[list[list[float]]]:
    stride = max(1, math.ceil(len(positions) / MAX_TOOL_PATH))
    rows = list(range(0, len(positions), stride))
    if rows[-1] != len(positions) - 1:
        rows.append(len(positions) - 1)
    tools: list[list[list[float]]] = [[], []]
    for k in rows:
        for arm, T in enumerate(workcell.tool_poses(positions[k])):
            tools[arm].append(T.translation.tolist())
    return tools


def _kinds(clearance: Clearance) -> list[int]:
    return [
        k
        for k, present in enumerate((bool(clearance.obstacles), True, clearance.checks_self))
        if present
    ]


def _least_sample(workcell, clearance, kind: int, positions, rows, deadline) -> int:
    """The sample among `rows` where the kind's least distance is smallest."""
    best, best_row = math.inf, rows[0]
    for k in rows:
        deadline.check()
        pin.forwardKinematics(workcell.model, workcell.data, positions[k])
        distance = clearance.least_distance(kind)
        if distance is not None and distance < best:
            best, best_row = distance, k
    return best_row


def _closest(
    workcell: Workcell, clearance: Clearance, times: np.ndarray, positions: np.ndarray, deadline
) -> list[SceneApproach]:
    """Each kind's closest approach: the least over evenly spread samples, then over every
    sample within one spacing of it, on the exact shapes."""
    count = len(positions)
    stride = max(1, math.ceil(count / CLOSEST_PROBES))
    marks = []
    for kind in _kinds(clearance):
        coarse = _least_sample(
            workcell, clearance, kind, positions, range(0, count, stride), deadline
        )
        window = range(max(0, coarse - stride), min(count, coarse + stride + 1))
        k = _least_sample(workcell, clearance, kind, positions, window, deadline)
        pin.forwardKinematics(workcell.model, workcell.data, positions[k])
        closest = clearance.closest_pair(kind)
        if closest is None:
            continue
        distance, a, b, point_a, point_b = closest
        marks.append(
            SceneApproach(
                kind=PAIR_KINDS[kind],
                distance=distance,
                time=float(times[k]),
                sample=k,
                between=(a, b),
                points=(point_a.tolist(), point_b.tolist()),
            )
        )
    return marks


def _limit_marks(
    workcell: Workcell, times: np.ndarray, positions: np.ndarray
) -> list[SceneLimitMark]:
    marks = []
    for j, name in enumerate(workcell.joint_names):
        lower, upper = workcell.lower[j], workcell.upper[j]
        if not (math.isfinite(lower) and math.isfinite(upper)):
            continue
        below, above = positions[:, j] - lower, upper - positions[:, j]
        k_low, k_high = int(np.argmin(below)), int(np.argmin(above))
        lower_side = below[k_low] <= above[k_high]
        k, margin = (k_low, below[k_low]) if lower_side else (k_high, above[k_high])
        if margin < NEAR_LIMIT * (upper - lower):
            marks.append(
                SceneLimitMark(
                    joint=name,
                    time=float(times[k]),
                    margin=float(margin),
                    side="lower" if lower_side else "upper",
                )
            )
    return marks


def _finite_or_none(values: np.ndarray) -> list[float | None]:
    return [float(v) if math.isfinite(v) else None for v in values]


def build_scene(
    scene: SceneRequest, deadline: Deadline = NO_DEADLINE, limits: PlanLimits | None = None
) -> Scene:
    """Errors name their field in the scene request (request.workcell..., trajectory...)."""
    limits = limits or PlanLimits()
    request = scene.request
    try:
        workcell, q0 = prepare(request, limits)
        clearance = (
            workcell_clearance(request, workcell, q0, deadline) if scene.trajectory else None
        )
    except InvalidInput as error:
        raise error.under("request") from None
    if request.workcell.model is not None:
        robots = [_shared_robot(request.workcell.model, workcell)]
    else:
        assert request.workcell.robots is not None  # the schema holds one of the two
        robots = [_robot(r, workcell, k, limits) for k, r in enumerate(request.workcell.robots)]
    commanded: list[ScenePath] = []
    tool_paths: list[list[list[float]]] = [[], []]
    closest: list[SceneApproach] = []
    limit_marks: list[SceneLimitMark] = []
    if scene.trajectory is not None and clearance is not None:
        times, positions = _positions(scene.trajectory, workcell, len(request.tasks))
        commanded = _commanded(request, workcell, scene.trajectory, positions)
        tool_paths = _tool_paths(workcell, positions)
        closest = _closest(workcell, clearance, times, positions, deadline)
        limit_marks = _limit_marks(workcell, times, positions)
    return Scene(
        robots=robots,
        obstacles=[o.model_dump() for o in request.workcell.obstacles],
        joint_names=workcell.joint_names,
        lower=_finite_or_none(workcell.lower),
        upper=_finite_or_none(workcell.upper),
        velocity=workcell.velocity_limit.tolist(),
        acceleration=workcell.acceleration_limit.tolist(),
        near_limit=NEAR_LIMIT,
        start=q0.tolist(),
        commanded=commanded,
        tool_paths=tool_paths,
        closest=closest,
        limit_marks=limit_marks,
    )
