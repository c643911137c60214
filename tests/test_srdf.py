"""A MoveIt SRDF's <disable_collisions> as allowed self collisions (robots[i].srdf): the
self pairs measured leave out every pair the SRDF disables (its pairs read here with
ElementTree, independently of solver/srdf.py), and an unreadable SRDF is a 422 naming it."""

from __future__ import annotations

import copy
import xml.etree.ElementTree as ET

from conftest import example_robot_data_dir
from in_process import ready_client
from planning import example

import schemas
from service.app import app
from solver.admission import PlanLimits, prepare
from solver.plan import workcell_clearance

# example-robot-data's Panda SRDF (whose pairs Tandem's own rules leave out already: adjacent,
# touching at home, never near), and one pair Tandem measures, disabled as a user would
SRDF = (example_robot_data_dir() / "panda_description/srdf/panda.srdf").read_text().replace(
    "</robot>", '<disable_collisions link1="panda_link2" link2="panda_link7" reason="User"/></robot>'
)


def _pandas(srdf: str | None) -> dict:
    body = copy.deepcopy(example("approach_screw_two_panda"))
    body["secondary"]["self_clearance"] = True
    if srdf is not None:
        for robot in body["workcell"]["robots"]:
            robot["srdf"] = srdf
    return body


def _measured(body: dict) -> set[frozenset[str]]:
    request = schemas.PlanRequest.model_validate(body)
    workcell, q0 = prepare(request, PlanLimits())
    clearance = workcell_clearance(request, workcell, q0)
    return {frozenset((clearance.links[i].name, clearance.links[j].name)) for i, j in clearance.self_pairs}


def test_an_srdf_disables_its_pairs_and_only_those():
    disabled = {
        frozenset((f"{arm}/{e.get('link1')}", f"{arm}/{e.get('link2')}"))
        for e in ET.fromstring(SRDF).iter("disable_collisions")
        for arm in ("left", "right")
    }
    without, with_srdf = _measured(_pandas(None)), _measured(_pandas(SRDF))
    assert without & disabled, "the SRDF must disable some pair measured without it"
    assert not with_srdf & disabled
    assert with_srdf == without - disabled


def test_an_unreadable_srdf_is_a_422_naming_it():
    with ready_client(app) as client:
        for srdf in ("<robot", "<not_robot/>"):
            response = client.post("/v1/plan", json=_pandas(srdf))
            assert response.status_code == 422, response.text
            assert response.json()["errors"][0]["loc"][-4:] == ["workcell", "robots", 0, "srdf"], response.text
