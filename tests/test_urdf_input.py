"""solver.urdf: the caps and checks on a raw URDF, and the chain pinocchio is given."""

from __future__ import annotations

import pytest

from schemas.robot import CATALOG_NAMES
from solver.catalog import CATALOG
from solver.chain import chain_from_urdf
from solver.errors import InvalidInput
from solver.urdf import URDFLimits, chain_urdf
from urdf_samples import arm_urdf, deep_urdf
from test_jacobians import PRISMATIC_URDF


def rejected(xml: str, limits: URDFLimits = URDFLimits(), base: str = "base_link", tip: str = "tip") -> InvalidInput:
    with pytest.raises(InvalidInput) as raised:
        chain_from_urdf(xml, base, tip, limits=limits)
    return raised.value


@pytest.mark.parametrize(
    ("xml", "limits", "words"),
    [
        (arm_urdf(), URDFLimits(max_bytes=500), "bytes; the limit is 500"),
        (arm_urdf(10), URDFLimits(max_joints=15), "16 joints; the limit is 15"),
        (arm_urdf(10), URDFLimits(max_links=10), "17 links; the limit is 10"),
        (deep_urdf(200), URDFLimits(), "129 joints deep (at link 'l128'); the limit is 128"),
        ("<robot name='r'>" + "<link name='x'>" + "<a>" * 40 + "</a>" * 40 + "</link></robot>", URDFLimits(), "nest more than 32"),
        ('<?xml version="1.0"?><!DOCTYPE r [<!ENTITY e "x">]><robot name="r">&e;</robot>', URDFLimits(), "DTDs"),
        ("<robot name='r'><link name='a'/><link name='b'/>"
         "<joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint>"
         "<joint name='k' type='fixed'><parent link='b'/><child link='a'/></joint></robot>", URDFLimits(), "loop"),
        ("<robot name='r'><link name='a'/><link name='a'/></robot>", URDFLimits(), "defined twice"),
        ("<robot name='r'><link name='a'/><joint name='j' type='fixed'><parent link='a'/><child link='b'/></joint></robot>",
         URDFLimits(), "not defined"),
        (arm_urdf(axis="0 0 0"), URDFLimits(), "is zero"),
        (arm_urdf(axis="1e300 0 0"), URDFLimits(), "out of bounds"),
        (arm_urdf(origin="0 0"), URDFLimits(), "needs 3 number(s)"),
        (arm_urdf(origin="0 0 abc"), URDFLimits(), "not 3 number(s)"),
        (arm_urdf(upper="inf"), URDFLimits(), "finite"),
        (arm_urdf(upper="2000"), URDFLimits(), "out of bounds"),
        (arm_urdf().replace('velocity="2"', 'velocity="5e-324"', 1), URDFLimits(), "velocity limit"),
        (arm_urdf(upper="-2.99999"), URDFLimits(), "upper must exceed lower by at least"),
    ],
)
def test_urdf_caps_and_checks_are_invalid_input_on_xml(xml, limits, words):
    error = rejected(xml, limits)
    assert error.loc == ("xml",) and words in error.msg, error.msg


def test_depth_within_the_cap_builds():
    assert chain_from_urdf(deep_urdf(100), "base_link", "tip").dof == 1


def test_pinocchio_is_given_only_the_chain():
    reduced = chain_urdf(PRISMATIC_URDF, "base", "l3")
    assert "grip" not in reduced and "finger" not in reduced and reduced.count("<joint ") == 3
    assert chain_urdf(arm_urdf(5000), "base_link", "tip", URDFLimits(max_joints=10_000, max_links=10_000)).count("<joint ") == 6


def test_numbers_off_the_chain_are_checked_but_their_semantics_are_not():
    off_chain = arm_urdf(1).replace('<joint name="o0" type="revolute">', '<joint name="o0" type="prismatic">')
    assert chain_from_urdf(off_chain.replace(f'<axis xyz="1 0 0"/>', '<axis xyz="0 0 0"/>'), "base_link", "tip").dof == 6
    error = rejected(off_chain.replace('<axis xyz="1 0 0"/>', '<axis xyz="nan 0 0"/>'))
    assert "joint 'o0'" in error.msg and "finite" in error.msg


def test_schema_catalog_enum_is_the_catalog():
    assert set(CATALOG_NAMES) == set(CATALOG)
