"""Build every catalog model and evaluate one workcell before reporting ready."""

from __future__ import annotations

import schemas
from solver.catalog import CATALOG, catalog_chain
from solver.kinematics import evaluate_kinematics


def warm_up() -> None:
    for name in CATALOG:
        catalog_chain(name)
    robots = [{"name": "a", "description": {"catalog": "ur5"}}, {"name": "b", "description": {"catalog": "ur5"}, "base": {"position": {"x": 1.0}}}]
    evaluate_kinematics(schemas.KinematicsRequest(workcell={"robots": robots}, positions=[0.1] * 12))
