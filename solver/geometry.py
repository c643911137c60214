"""An arm's own collision model, read from its URDF's <collision> elements by pinocchio.

The document pinocchio reads is the checked chain (solver.urdf) with the links fixed to it
(a UR5's ee_link, a Panda's hand) and no <visual>. Every mesh in it is one the caller
handed over: a request's inline files (written to a private temporary folder, their
names chosen here) or a catalog robot's vendored ones (solver/models/example-robot-data,
found as `package://` URIs). A URI that is neither is refused, so a URDF can never make the
service read a file of its choosing. Each geometry object is returned with the chain
joint it moves with (None: fixed to the arm's base) and its placement in that joint's
frame, the frames the workcell's joints share with the URDF's.
"""

from __future__ import annotations

import tempfile
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path, PurePosixPath
from xml.etree.ElementTree import tostring

import coal
import numpy as np
import pinocchio as pin

from .errors import InvalidInput
from .urdf import URDFLimits, reduced_urdf

MESH_SUFFIXES = (".stl", ".obj", ".dae")
CATALOG_MESHES = "models"  # solver/models holds example-robot-data/robots/... (package://)


_Z = np.array([0.0, 0.0, 1.0])


def rotation_z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation taking z onto the unit vector `direction` (a capsule's or cylinder's axis)."""
    return pin.Quaternion.FromTwoVectors(_Z, direction).toRotationMatrix()


class MissingMesh(InvalidInput):
    """The URDF names a mesh that was not sent with it."""


@dataclass(frozen=True)
class GeometryLimits:
    """What one arm's collision model may hold."""

    max_triangles: int = 200_000  # over every mesh of the arm
    max_shapes: int = 256  # <collision> elements


@dataclass(frozen=True)
class LinkGeometry:
    """One <collision> element: its link, the chain joint it moves with (None: fixed to the
    base link) and its shape (a coal primitive, or a BVH mesh) placed in that joint's frame
    (or the base link's). `hull`: the shape itself, or a mesh's convex hull (it contains the
    mesh, so its distances are lower bounds of the mesh's); `center`, `radius`: a sphere
    about the hull's bounding-box centre (shape frame) that contains it."""

    name: str  # pinocchio's: <link>_<index>
    link: str
    joint: str | None
    shape: coal.CollisionGeometry
    placement: pin.SE3
    hull: coal.CollisionGeometry
    center: np.ndarray
    radius: float


def shaped(
    name: str, link: str, joint: str | None, shape: coal.CollisionGeometry, placement: pin.SE3
) -> LinkGeometry:
    """A shape with its hull (a mesh's convex hull, or the shape) and bounding sphere."""
    hull = shape
    if isinstance(shape, coal.BVHModelBase):
        _check_solid(shape)
        shape.buildConvexHull(True, "Qt")
        hull = shape.convex
    hull.computeLocalAABB()
    return LinkGeometry(
        name,
        link,
        joint,
        shape,
        placement,
        hull,
        np.array(hull.aabb_center),
        float(hull.aabb_radius),
    )


class FlatMesh(ValueError):
    """A mesh whose points span no volume (a plate, a line, a vertex at NaN or infinity): it
    has no convex hull."""


def _check_solid(mesh: coal.BVHModelBase) -> None:
    """Refuse a mesh with a vertex that is not finite, or whose points lie in a plane (qhull,
    which builds the hull, would fail on them, and on a plate can bring the process down): the
    spread of its points across their flattest direction must be a millionth of their extent
    at least."""
    points = np.asarray(mesh.vertices(), dtype=np.float64)
    if not np.isfinite(points).all():
        raise FlatMesh("a vertex is not a finite number (NaN or infinite)")
    if len(points) < 4:
        raise FlatMesh(f"{len(points)} points span no volume")
    centered = points - points.mean(axis=0)
    spread = np.linalg.svd(centered, compute_uv=False)
    if not spread[-1] > 1e-6 * spread[0]:
        raise FlatMesh("its points lie in a plane (a collision mesh must enclose a volume)")


def _link_geometry(model: pin.Model, g: pin.GeometryObject) -> LinkGeometry:
    joint = model.names[g.parentJoint] if g.parentJoint else None
    return shaped(g.name, model.frames[g.parentFrame].name, joint, g.geometry, g.placement.copy())


def mesh_from_file(data: bytes, suffix: str, limits: GeometryLimits = GeometryLimits()):
    """A mesh (BVH) from a file's bytes (STL, OBJ or DAE by `suffix`), read by coal from a
    private temporary file. Errors (InvalidInput) name the field: data."""
    with tempfile.TemporaryDirectory(prefix="tandem-meshes-") as folder:
        path = Path(folder) / f"part{suffix}"
        path.write_bytes(data)
        try:
            mesh = coal.MeshLoader().load(str(path))
        except ValueError as error:
            raise InvalidInput(
                ("data",), f"the mesh could not be read: {_loader_reason(str(error))}"
            ) from None
    if mesh.num_tris > limits.max_triangles:
        raise InvalidInput(
            ("data",),
            f"the mesh holds {mesh.num_tris} triangles; the limit is {limits.max_triangles}",
        )
    return mesh


def catalog_mesh_folder() -> Path:
    return Path(str(resources.files("solver").joinpath(CATALOG_MESHES)))


def collision_geometry(
    xml: str,
    base_link: str,
    tip_link: str,
    meshes: Mapping[str, bytes],
    catalog: bool = False,
    urdf_limits: URDFLimits = URDFLimits(),
    limits: GeometryLimits = GeometryLimits(),
) -> list[LinkGeometry]:
    """The collision model of the base_link..tip_link chain and the links fixed to it.
    `meshes`: the mesh files by their URI as written in the URDF; `catalog`: also the
    vendored catalog meshes (package:// URIs). Errors (InvalidInput) name the field: xml,
    or meshes with the URI."""
    for uri in meshes:
        if f'"{uri}"' not in xml and f"'{uri}'" not in xml:
            raise InvalidInput(("meshes", uri), f"the URDF names no mesh '{uri}'")
    document = reduced_urdf(xml, base_link, tip_link, urdf_limits, fixed_subtrees=True)
    for link in document.findall("link"):
        for visual in link.findall("visual"):
            link.remove(visual)
    count = sum(len(link.findall("collision")) for link in document.findall("link"))
    if count > limits.max_shapes:
        raise InvalidInput(
            ("xml",),
            f"the chain has {count} <collision> elements; the limit is {limits.max_shapes}",
        )
    with tempfile.TemporaryDirectory(prefix="tandem-meshes-") as folder:
        written = _place_meshes(document, meshes, catalog, Path(folder))
        text = tostring(document, encoding="unicode")
        model = pin.buildModelFromXML(text)
        try:
            geometry = pin.buildGeomFromUrdfString(
                model, text, pin.COLLISION, package_dirs=[str(catalog_mesh_folder())]
            )
        except ValueError as error:  # coal's mesh loader: a corrupt or empty file
            raise _unreadable(str(error), written) from None
    triangles = sum(int(getattr(g.geometry, "num_tris", 0)) for g in geometry.geometryObjects)
    if triangles > limits.max_triangles:
        raise InvalidInput(
            ("meshes",),
            f"the meshes hold {triangles} triangles; the limit is {limits.max_triangles}",
        )
    shapes = []
    for g in geometry.geometryObjects:
        try:
            shapes.append(_link_geometry(model, g))
        except FlatMesh as flat:
            sent = written.get(g.meshPath)
            loc = ("meshes", sent) if sent else ("meshes",)
            raise InvalidInput(loc, f"mesh '{sent or g.meshPath}': {flat}") from None
    check_meshes(meshes, set(written.values()), limits)
    return shapes


def check_meshes(
    meshes: Mapping[str, bytes],
    read: Collection[str] = (),
    limits: GeometryLimits = GeometryLimits(),
) -> None:
    """Every mesh sent and not in `read` (the collision model's): a <visual>'s, or all of
    them when capsules stand in, read by coal too, within the triangle limit. What the
    service stores (a job's request) and the viewer draws is then a mesh, never any bytes.
    Errors (InvalidInput) name the field: meshes with the URI."""
    triangles = 0
    for uri, data in meshes.items():
        if uri in read:
            continue
        suffix = PurePosixPath(uri).suffix.lower()
        if suffix not in MESH_SUFFIXES:
            raise InvalidInput(
                ("meshes", uri), f"mesh '{uri}': the formats read are STL, OBJ and DAE"
            )
        try:
            triangles += mesh_from_file(data, suffix, limits).num_tris
        except InvalidInput as error:
            raise InvalidInput(("meshes", uri), f"mesh '{uri}': {error.msg}") from None
        if triangles > limits.max_triangles:
            raise InvalidInput(
                ("meshes", uri),
                f"the meshes not in the collision model hold {triangles} triangles or more; "
                f"the limit is {limits.max_triangles}",
            )


def _place_meshes(document, meshes: Mapping[str, bytes], catalog: bool, folder: Path):
    """Point every <mesh> of the document at a file handed over: an inline one, written
    into `folder` under a name chosen here, or (catalog) a vendored package:// one. Returns
    {written file: the URI it was sent under}."""
    written: dict[str, str] = {}
    for index, mesh in enumerate(document.iter("mesh")):
        uri = mesh.get("filename", "")
        if uri in meshes:
            suffix = PurePosixPath(uri).suffix.lower()
            if suffix not in MESH_SUFFIXES:
                raise InvalidInput(
                    ("meshes", uri), f"mesh '{uri}': the formats read are STL, OBJ and DAE"
                )
            path = folder / f"{index}{suffix}"
            path.write_bytes(meshes[uri])
            mesh.set("filename", str(path))
            written[str(path)] = uri
        elif not (
            catalog
            and uri.startswith("package://example-robot-data/")
            and ".." not in PurePosixPath(uri).parts
        ):
            raise MissingMesh(
                ("meshes",),
                f"the URDF's mesh '{uri}' is not among the meshes sent with it "
                "(description.urdf.meshes, by that URI)",
            )
    return written


def _loader_reason(message: str) -> str:
    """What coal's mesh loader says is wrong, without its source location and hint."""
    reason = message.split("message:")[-1].split("Hint:")[0].strip().splitlines()
    return " ".join(line.strip() for line in reason[1:3]) or "unreadable"


def _unreadable(message: str, written: dict[str, str]) -> InvalidInput:
    """coal's loader message as InvalidInput naming the mesh's URI."""
    sent = next((uri for path, uri in written.items() if path in message), None)
    detail = _loader_reason(message)
    if sent is None:
        return InvalidInput(("meshes",), f"a mesh could not be read: {detail}")
    return InvalidInput(("meshes", sent), f"mesh '{sent}' could not be read: {detail}")
