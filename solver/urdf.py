"""A URDF checked and cut down to one chain before pinocchio sees it.

pinocchio's URDF parser recurses once per joint along a branch (a few thousand nested joints
overflow a thread's stack and the process is gone) and puts every joint of the document into
the model, at a cost that grows with the square of their number. So the raw text is measured
first, then parsed once by defusedxml (no DTD, no entities) into a plain element tree, with the
element nesting bounded while it is read; counts, the kinematic tree's depth and every number
are checked on that tree by loops (no recursion), and pinocchio gets a document holding only
the links and joints from base_link to tip_link.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from xml.etree.ElementTree import Element, ParseError, TreeBuilder, tostring

from defusedxml import DefusedXmlException
from defusedxml.ElementTree import DefusedXMLParser

from schemas.bounds import MAX_DISTANCE, MAX_JOINT_POSITION, MIN_NORM

from .errors import InvalidInput

MAX_ELEMENT_NESTING = 32  # a URDF nests about 6 deep (robot/link/visual/geometry/mesh)
MOVING_JOINTS = ("revolute", "continuous", "prismatic")


@dataclass(frozen=True)
class URDFLimits:
    """What one URDF may hold (the service sets them from TANDEM_URDF_MAX_*)."""

    max_bytes: int = 2_000_000  # UTF-8 bytes of the XML
    max_links: int = 1000
    max_joints: int = 1000
    max_depth: int = 128  # joints on the longest path from a root link


# The numbers urdfdom reads: element -> {attribute: (how many, largest magnitude or None)}.
_NUMBERS: dict[str, dict[str, tuple[int, float | None]]] = {
    "origin": {"xyz": (3, MAX_DISTANCE), "rpy": (3, None)},
    "axis": {"xyz": (3, MAX_DISTANCE)},
    "limit": {
        "lower": (1, MAX_JOINT_POSITION),
        "upper": (1, MAX_JOINT_POSITION),
        "velocity": (1, None),
        "effort": (1, None),
    },
    "safety_controller": {
        "soft_lower_limit": (1, None),
        "soft_upper_limit": (1, None),
        "k_position": (1, None),
        "k_velocity": (1, None),
    },
    "dynamics": {"damping": (1, None), "friction": (1, None)},
    "calibration": {"rising": (1, None), "falling": (1, None), "reference_position": (1, None)},
    "mimic": {"multiplier": (1, None), "offset": (1, None)},
    "mass": {"value": (1, None)},
    "inertia": {name: (1, None) for name in ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")},
    "box": {"size": (3, MAX_DISTANCE)},
    "cylinder": {"radius": (1, MAX_DISTANCE), "length": (1, MAX_DISTANCE)},
    "capsule": {"radius": (1, MAX_DISTANCE), "length": (1, MAX_DISTANCE)},
    "sphere": {"radius": (1, MAX_DISTANCE)},
    "mesh": {"scale": (3, None)},
    "color": {"rgba": (4, None)},
}


def _xml_error(msg: str) -> InvalidInput:
    return InvalidInput(("xml",), msg)


class _NestingBound:
    """An ElementTree parser target that refuses nesting deeper than MAX_ELEMENT_NESTING
    while the document is read (before a deep tree exists)."""

    def __init__(self) -> None:
        self._builder = TreeBuilder()
        self._depth = 0

    def start(self, tag, attrs):
        self._depth += 1
        if self._depth > MAX_ELEMENT_NESTING:
            raise _xml_error(
                f"elements nest more than {MAX_ELEMENT_NESTING} deep; a URDF's nest about 6 deep"
            )
        return self._builder.start(tag, attrs)

    def end(self, tag):
        self._depth -= 1
        return self._builder.end(tag)

    def data(self, text):
        return self._builder.data(text)

    def close(self):
        return self._builder.close()


def _parse(xml: str, limits: URDFLimits) -> Element:
    size = len(xml.encode("utf-8", errors="surrogatepass"))
    if size > limits.max_bytes:
        raise _xml_error(f"the URDF is {size} bytes; the limit is {limits.max_bytes}")
    parser = DefusedXMLParser(target=_NestingBound(), forbid_dtd=True)
    try:
        parser.feed(xml)
        root = parser.close()
    except ParseError as error:
        raise _xml_error(f"malformed XML: {error}") from None
    except DefusedXmlException as error:
        raise _xml_error(
            f"DTDs, entities and external references are not accepted in a URDF "
            f"({type(error).__name__})"
        ) from None
    if root.tag != "robot":
        raise _xml_error(f"root element is <{root.tag}>, a URDF's is <robot>")
    return root


def _check_numbers(owner: str, element: Element) -> None:
    """Every number urdfdom would read below a <link> or <joint>: well formed, finite and
    within bounds."""
    for node in element.iter():
        for attribute, (count, bound) in _NUMBERS.get(node.tag, {}).items():
            text = node.get(attribute)
            if text is None:
                continue
            where = f'{owner}: <{node.tag} {attribute}="{text[:60]}">'
            try:
                values = [float(part) for part in text.split()]
            except ValueError:
                raise _xml_error(f"{where} is not {count} number(s)") from None
            if len(values) != count:
                raise _xml_error(f"{where} needs {count} number(s), has {len(values)}")
            if not all(math.isfinite(v) for v in values):
                raise _xml_error(f"{where} must be finite")
            if bound is not None and max(abs(v) for v in values) > bound:
                raise _xml_error(f"{where} is out of bounds: each value must be within +-{bound:g}")


def _check_axis(name: str, joint: Element) -> None:
    axis = joint.find("axis")
    xyz = None if axis is None else axis.get("xyz")
    if xyz is None:
        return  # urdfdom's default, 1 0 0
    if not math.hypot(*(float(v) for v in xyz.split())) > MIN_NORM:
        raise _xml_error(
            f"joint '{name}': <axis xyz=\"{xyz}\"> is zero; a moving joint needs a direction"
        )


@dataclass
class _Tree:
    links: dict[str, Element]
    parent_joint: dict[str, Element]  # child link -> the joint that carries it
    parent_link: dict[str, str]  # child link -> parent link


def _unique_name(element: Element, kind: str, seen) -> str:
    """The element's name, refused when missing or already in `seen`; its numbers checked."""
    name = element.get("name")
    if not name:
        raise _xml_error(f"a <{kind}> has no name")
    if name in seen:
        raise _xml_error(f"{kind} '{name}' is defined twice")
    _check_numbers(f"{kind} '{name}'", element)
    return name


def _tree(root: Element, limits: URDFLimits) -> _Tree:
    links: dict[str, Element] = {}
    joints = root.findall("joint")
    if len(joints) > limits.max_joints:
        raise _xml_error(f"the URDF has {len(joints)} joints; the limit is {limits.max_joints}")
    link_elements = root.findall("link")
    if len(link_elements) > limits.max_links:
        raise _xml_error(
            f"the URDF has {len(link_elements)} links; the limit is {limits.max_links}"
        )
    for link in link_elements:
        links[_unique_name(link, "link", links)] = link
    tree = _Tree(links, {}, {})
    joint_names: set[str] = set()
    for joint in joints:
        name = _unique_name(joint, "joint", joint_names)
        joint_names.add(name)
        parent, child = joint.find("parent"), joint.find("child")
        if parent is None or child is None or not parent.get("link") or not child.get("link"):
            raise _xml_error(f"joint '{name}' needs <parent link=...> and <child link=...>")
        parent_name, child_name = parent.get("link"), child.get("link")
        for end in (parent_name, child_name):
            if end not in links:
                raise _xml_error(f"joint '{name}' names link '{end}', which is not defined")
        assert parent_name is not None and child_name is not None  # both are defined links
        if child_name in tree.parent_joint:
            raise _xml_error(
                f"link '{child_name}' is the child of two joints "
                f"('{tree.parent_joint[child_name].get('name')}', '{name}')"
            )
        tree.parent_joint[child_name] = joint
        tree.parent_link[child_name] = parent_name
    _check_depth(tree, limits)
    return tree


def _check_depth(tree: _Tree, limits: URDFLimits) -> None:
    """Joints from a root to each link, by walking up with memoised depths (each link once)."""
    depth: dict[str, int] = {}
    for start in tree.links:
        path = []
        node = start
        while node not in depth:
            if node not in tree.parent_link:
                depth[node] = 0
                break
            path.append(node)
            if len(path) > len(tree.parent_link):
                raise _xml_error(f"the joints form a loop through link '{start}'; a URDF is a tree")
            node = tree.parent_link[node]
        level = depth[node]
        for name in reversed(path):
            level += 1
            depth[name] = level
        if level > limits.max_depth:
            raise _xml_error(
                f"the kinematic tree is {level} joints deep (at link '{start}'); the limit is "
                f"{limits.max_depth}"
            )


def chain_urdf(xml: str, base_link: str, tip_link: str, limits: URDFLimits = URDFLimits()) -> str:
    """The URDF reduced to the base_link..tip_link chain (base_link its root; materials kept),
    after every check above. Errors name the field: xml, base_link or tip_link."""
    return tostring(reduced_urdf(xml, base_link, tip_link, limits), encoding="unicode")


def reduced_urdf(
    xml: str,
    base_link: str,
    tip_link: str,
    limits: URDFLimits = URDFLimits(),
    fixed_subtrees: bool = False,
) -> Element:
    """chain_urdf's document as an element tree; with `fixed_subtrees`, also the links fixed
    to the chain's links (a UR5's ee_link, a Panda's hand), which carry collision geometry
    but no joint of the chain."""
    root = _parse(xml, limits)
    tree = _tree(root, limits)
    for field, name in (("base_link", base_link), ("tip_link", tip_link)):
        if name not in tree.links:
            known = ", ".join(sorted(tree.links)[:40])
            raise InvalidInput((field,), f"unknown link '{name}'; the URDF's links are: {known}")
    chain: list[Element] = []
    node = tip_link
    while node != base_link:
        if node not in tree.parent_joint:
            raise InvalidInput(
                ("tip_link",), f"'{tip_link}' is not downstream of base_link '{base_link}'"
            )
        chain.append(tree.parent_joint[node])
        node = tree.parent_link[node]
    chain.reverse()
    for joint in chain:
        joint_name, kind = joint.get("name", ""), joint.get("type")
        if kind in ("revolute", "prismatic") and joint.find("limit") is None:
            raise _xml_error(f"joint '{joint_name}' is {kind} but has no <limit>")
        if kind in MOVING_JOINTS:
            _check_axis(joint_name, joint)
    reduced = Element("robot", dict(root.attrib))
    reduced.extend(root.findall("material"))
    reduced.append(tree.links[base_link])
    chain_links = [base_link]
    for joint in chain:
        child = joint.find("child")
        assert child is not None  # every joint was read with its child link
        chain_links.append(child.get("link", ""))
        reduced.append(tree.links[chain_links[-1]])
        reduced.append(joint)
    if fixed_subtrees:
        for link, joint in _fixed_descendants(tree, chain_links):
            reduced.append(tree.links[link])
            reduced.append(joint)
    return reduced


def _fixed_descendants(tree: _Tree, chain_links: list[str]) -> list[tuple[str, Element]]:
    """(link, its fixed joint) for every link reached from the chain's links through fixed
    joints alone, off the chain, parents first."""
    on_chain = set(chain_links)
    children: dict[str, list[str]] = {}
    for child, parent in tree.parent_link.items():
        children.setdefault(parent, []).append(child)
    found: list[tuple[str, Element]] = []
    pending = list(chain_links)
    while pending:
        for child in children.get(pending.pop(), []):
            joint = tree.parent_joint[child]
            if child not in on_chain and joint.get("type") == "fixed":
                found.append((child, joint))
                pending.append(child)
    return found
