"""Generated URDFs for the input tests: a deep chain of fixed joints, a small arm with joints
off its chain."""

from __future__ import annotations

LIMIT = '<limit lower="-3" upper="3" velocity="2" effort="1"/>'


def deep_urdf(fixed_joints: int) -> str:
    """A chain of fixed joints (each link 1 mm on), then one revolute joint to `tip`."""
    parts = ['<robot name="deep"><link name="base_link"/>']
    parent = "base_link"
    for i in range(fixed_joints):
        parts.append(f'<link name="l{i}"/><joint name="f{i}" type="fixed"><parent link="{parent}"/>'
                     f'<child link="l{i}"/><origin xyz="0 0 0.001"/></joint>')
        parent = f"l{i}"
    parts.append(f'<link name="tip"/><joint name="turn" type="revolute"><parent link="{parent}"/><child link="tip"/>'
                 f'<axis xyz="0 0 1"/>{LIMIT}</joint></robot>')
    return "".join(parts)


def arm_urdf(off_chain_joints: int = 0, axis: str = "0 0 1", origin: str = "0 0 0.1", upper: str = "3") -> str:
    """A 6-joint arm base_link..tip, and revolute joints off the chain hanging from base_link."""
    parts = ['<robot name="wide"><link name="base_link"/>']
    parent = "base_link"
    for i in range(6):
        child = "tip" if i == 5 else f"a{i}"
        parts.append(f'<link name="{child}"/><joint name="j{i}" type="revolute"><parent link="{parent}"/>'
                     f'<child link="{child}"/><origin xyz="{origin}" rpy="0 0.3 0"/><axis xyz="{axis if i == 2 else "0 0 1"}"/>'
                     f'<limit lower="-3" upper="{upper}" velocity="2" effort="1"/></joint>')
        parent = child
    for i in range(off_chain_joints):
        parts.append(f'<link name="o{i}"/><joint name="o{i}" type="revolute"><parent link="base_link"/>'
                     f'<child link="o{i}"/><axis xyz="1 0 0"/>{LIMIT}</joint>')
    parts.append("</robot>")
    return "".join(parts)


def torso_two_ur5_urdf() -> str:
    """Two UR5s (the vendored URDF, names prefixed left_ / right_, without geometry) on one
    1 m plate that turns about z on a waist joint at its middle: the left base 0.5 m along
    -x, the right along +x turned by pi, as the examples' two-UR5 workcells stand."""
    from pathlib import Path
    from xml.etree import ElementTree as ET

    source = Path(__file__).resolve().parent.parent / "solver" / "models" / "ur5_robot.urdf"
    robot = ET.Element("robot", name="torso_two_ur5")
    ET.SubElement(robot, "link", name="base_link")
    ET.SubElement(robot, "link", name="plate")
    waist = ET.SubElement(robot, "joint", name="waist", type="revolute")
    ET.SubElement(waist, "parent", link="base_link")
    ET.SubElement(waist, "child", link="plate")
    ET.SubElement(waist, "axis", xyz="0 0 1")
    ET.SubElement(waist, "limit", lower="-1.5", upper="1.5", velocity="1", effort="100")
    for side, xyz, rpy in (("left", "-0.5 0 0", "0 0 0"), ("right", "0.5 0 0", "0 0 3.141592653589793")):
        arm = ET.fromstring(source.read_text())
        for element in arm:
            if element.tag not in ("link", "joint") or "world" in element.get("name", ""):
                continue  # the URDF's own world link and joint: the plate holds it
            element.set("name", f"{side}_{element.get('name')}")
            for tag in ("visual", "collision"):
                for child in element.findall(tag):
                    element.remove(child)
            for ref in (*element.findall("parent"), *element.findall("child")):
                ref.set("link", f"{side}_{ref.get('link')}")
            robot.append(element)
        mount = ET.SubElement(robot, "joint", name=f"{side}_mount", type="fixed")
        ET.SubElement(mount, "parent", link="plate")
        ET.SubElement(mount, "child", link=f"{side}_base_link")
        ET.SubElement(mount, "origin", xyz=xyz, rpy=rpy)
    return ET.tostring(robot, encoding="unicode")
