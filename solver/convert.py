"""The solver's entry boundary: wire models (schemas) in, solver objects out, and back.
Nothing below this module sees pydantic."""

from __future__ import annotations

import base64
import binascii

import coal
import numpy as np
import pinocchio as pin

import schemas

from .catalog import CATALOG, catalog_chain, catalog_geometry
from .chain import Chain, DHRow, chain_from_dh, chain_from_urdf
from .errors import InvalidInput
from .geometry import (
    FlatMesh,
    LinkGeometry,
    MissingMesh,
    check_meshes,
    collision_geometry,
    mesh_from_file,
    rotation_z_to,
    shaped,
)
from .urdf import URDFLimits
from .workcell import Arm, Workcell, link_radii


def vector_from_schema(v: schemas.Vector3) -> np.ndarray:
    return np.array(v.as_list())


def se3_from_pose(pose: schemas.Pose) -> pin.SE3:
    q = pose.orientation
    rotation = pin.Quaternion(q.w, q.x, q.y, q.z).normalized().toRotationMatrix()
    return pin.SE3(rotation, np.array(pose.position.as_list()))


def pose_from_se3(placement: pin.SE3) -> schemas.PoseOutput:
    x, y, z, w = pin.Quaternion(placement.rotation).coeffs()
    px, py, pz = placement.translation
    return schemas.PoseOutput(
        position=schemas.PointOutput(x=px, y=py, z=pz),
        orientation=schemas.QuaternionOutput(x=x, y=y, z=z, w=w),
    )


def chain_from_description(
    description: schemas.RobotDescription, urdf_limits: URDFLimits = URDFLimits()
) -> Chain:
    """Errors are located relative to the description."""
    if isinstance(description, schemas.DHDescription):
        rows = [DHRow(**link.model_dump()) for link in description.dh.links]
        return chain_from_dh(rows, description.dh.convention)
    if isinstance(description, schemas.URDFDescription):
        urdf = description.urdf
        try:
            return chain_from_urdf(
                urdf.xml, urdf.base_link, urdf.tip_link, urdf.acceleration, urdf_limits
            )
        except InvalidInput as error:
            raise error.under("urdf") from None
    # The schema's enum and the catalog agree (a test checks).
    if description.catalog not in CATALOG:
        raise InvalidInput(
            ("catalog",),
            f"unknown catalog robot '{description.catalog}'; known: {', '.join(CATALOG)}",
        )
    return catalog_chain(description.catalog)


def arm_from_robot(robot: schemas.Robot, index: int, urdf_limits: URDFLimits = URDFLimits()) -> Arm:
    try:
        chain = chain_from_description(robot.description, urdf_limits)
    except InvalidInput as error:
        raise error.under("description") from None
    geometry, warning = geometry_from_robot(robot, urdf_limits)
    try:
        parts = parts_from_tool(robot.tool, chain)
    except InvalidInput as error:
        raise error.under("tool") from None
    return Arm(
        name=robot.name or f"robot{index + 1}",
        chain=chain,
        base=se3_from_pose(robot.base),
        tool=se3_from_pose(robot.tool),
        link_radius=link_radii(robot.link_radius, chain.dof),
        geometry=geometry,
        geometry_warning=warning,
        parts=parts,
    )


def _decoded(text: str, loc: tuple[str | int, ...]) -> bytes:
    """A file sent as base64; InvalidInput at `loc` when it is not base64."""
    try:
        return base64.b64decode(text, validate=True)
    except binascii.Error:
        raise InvalidInput(loc, "not valid base64") from None


def parts_from_tool(tool: schemas.Tool, chain: Chain) -> tuple[LinkGeometry, ...]:
    """The held part's shapes (tool.geometry) as shapes on the arm's last joint."""
    in_joint = chain.tip * se3_from_pose(tool)
    joint = chain.joints[-1].name
    parts = []
    for k, part in enumerate(tool.geometry):
        shape: coal.CollisionGeometry
        if part.type == "sphere":
            shape, pose = (
                coal.Sphere(part.radius),
                pin.SE3(np.eye(3), vector_from_schema(part.center)),
            )
        elif part.type == "capsule":
            a, b = vector_from_schema(part.a), vector_from_schema(part.b)
            length = float(np.linalg.norm(b - a))
            rotation = rotation_z_to((b - a) / length) if length > 1e-9 else np.eye(3)
            shape, pose = coal.Capsule(part.radius, length), pin.SE3(rotation, (a + b) / 2)
        elif part.type == "box":
            shape, pose = coal.Box(*vector_from_schema(part.size)), se3_from_pose(part.pose)
        elif part.type == "cylinder":
            shape, pose = coal.Cylinder(part.radius, part.length), se3_from_pose(part.pose)
        else:
            data = _decoded(part.data, ("geometry", k, "data"))
            try:
                shape = mesh_from_file(data, f".{part.format}")
            except InvalidInput as error:
                raise error.under("geometry", k) from None
            pose = se3_from_pose(part.pose)
        try:
            parts.append(shaped(f"part{k}", "tool", joint, shape, in_joint * pose))
        except FlatMesh as flat:
            raise InvalidInput(("geometry", k, "data"), f"the mesh: {flat}") from None
    return tuple(parts)


def _check_sent_meshes(urdf: schemas.URDFChain) -> None:
    """The meshes a URDF description sent, read where no collision model reads them."""
    meshes = {
        uri: _decoded(text, ("description", "urdf", "meshes", uri))
        for uri, text in urdf.meshes.items()
    }
    try:
        check_meshes(meshes)
    except InvalidInput as error:
        raise error.under("description", "urdf") from None


def geometry_from_robot(
    robot: schemas.Robot, urdf_limits: URDFLimits = URDFLimits()
) -> tuple[tuple[LinkGeometry, ...], str | None]:
    """The arm's collision model as `collision` asks: the URDF's (a catalog robot's from its
    vendored meshes, a request's from its inline ones), or () for the capsules; and, for
    'auto' on a URDF whose meshes were not all sent, why the capsules stand in."""
    description = robot.description
    geometry: tuple[LinkGeometry, ...] = ()
    if robot.collision == "capsules":
        if isinstance(description, schemas.URDFDescription):
            _check_sent_meshes(description.urdf)
        return geometry, None
    if isinstance(description, schemas.CatalogDescription) and description.catalog in CATALOG:
        geometry = catalog_geometry(description.catalog)
    elif isinstance(description, schemas.URDFDescription):
        urdf = description.urdf
        meshes = {
            uri: _decoded(text, ("description", "urdf", "meshes", uri))
            for uri, text in urdf.meshes.items()
        }
        try:
            geometry = tuple(
                collision_geometry(
                    urdf.xml, urdf.base_link, urdf.tip_link, meshes, False, urdf_limits
                )
            )
        except MissingMesh as missing:
            if robot.collision == "urdf":
                raise missing.under("description", "urdf") from None
            _check_sent_meshes(urdf)
            return (), f"{missing.msg}: link capsules (link_radius) stand in for its geometry"
        except InvalidInput as error:
            raise error.under("description", "urdf") from None
    if robot.collision == "urdf" and not geometry:
        raise InvalidInput(
            ("collision",),
            "'urdf' needs a URDF with <collision> elements on the chain; this description has "
            "none (use 'auto' or 'capsules')",
        )
    return geometry, None


def workcell_from_schema(
    workcell: schemas.Workcell, urdf_limits: URDFLimits = URDFLimits()
) -> Workcell:
    """Errors are located relative to the workcell; urdf_limits caps each URDF (solver.urdf)."""
    if workcell.model is not None:
        try:
            return shared_workcell(workcell.model, urdf_limits)
        except InvalidInput as error:
            raise error.under("model") from None
    assert workcell.robots is not None  # the schema holds one of robots / model
    arms = []
    for index, robot in enumerate(workcell.robots):
        try:
            arms.append(arm_from_robot(robot, index, urdf_limits))
        except InvalidInput as error:
            raise error.under("robots", index) from None
    return Workcell((arms[0], arms[1]))  # the schema holds a workcell to two robots


def shared_workcell(model: schemas.SharedModel, urdf_limits: URDFLimits = URDFLimits()) -> Workcell:
    """One URDF with two tips: the joints the two chains (base link to each tip) start
    with in common are shared, counted once, first; each arm keeps the rest, its base the
    last shared joint's frame (link capsules; a shared model has no <collision> reading
    yet)."""
    urdf = model.description.urdf
    chains = []
    for k, arm in enumerate(model.arms):
        try:
            chains.append(
                chain_from_urdf(
                    urdf.xml, urdf.base_link, arm.tip_link, urdf.acceleration, urdf_limits
                )
            )
        except InvalidInput as error:
            field = error.loc[-1] if error.loc else "xml"
            if field == "tip_link":
                raise InvalidInput(("arms", k, "tip_link"), error.msg) from None
            raise error.under("description", "urdf") from None
    first, second = chains
    shared = 0
    while (
        shared < min(first.dof, second.dof)
        and first.joints[shared].name == second.joints[shared].name
    ):
        shared += 1
    for k, chain in enumerate(chains):
        if chain.dof == shared:
            raise InvalidInput(
                ("arms", k, "tip_link"),
                "the arm has no joint of its own: its tip is on the way to the other tip",
            )
    base = se3_from_pose(model.base)
    arms = []
    for k, (arm, chain) in enumerate(zip(model.arms, chains)):
        own = Chain(chain.joints[shared:], chain.tip)
        try:
            parts = parts_from_tool(arm.tool, own)
        except InvalidInput as error:
            raise error.under("arms", k, "tool") from None
        arms.append(
            Arm(
                name=arm.name,
                chain=own,
                base=pin.SE3.Identity() if shared else base,
                tool=se3_from_pose(arm.tool),
                link_radius=(model.link_radius,) * own.dof,
                parts=parts,
            )
        )
    if arms[0].name == arms[1].name:
        raise InvalidInput(("arms", 1, "name"), f"both arms are named '{arms[0].name}'")
    return Workcell((arms[0], arms[1]), first.joints[:shared], base, model.link_radius)
