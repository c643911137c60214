"""GET /v1/robots: the built-in catalog."""

from __future__ import annotations

import math

from fastapi import APIRouter

from schemas import CatalogEntry, JointLimits
from solver.catalog import CATALOG, catalog_chain

router = APIRouter(prefix="/v1", tags=["robots"])


def _finite_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


@router.head("/robots", include_in_schema=False)  # HEAD wherever GET is (RFC 9110)
@router.get("/robots", operation_id="listRobots")
def list_robots() -> list[CatalogEntry]:
    """The catalog: usable as {"catalog": name} in a robot's description."""
    entries = []
    for name, model in CATALOG.items():
        chain = catalog_chain(name)
        entries.append(
            CatalogEntry(
                name=name,
                description=model.description,
                joint_count=chain.dof,
                joint_names=[j.name for j in chain.joints],
                limits=[
                    JointLimits(
                        lower=_finite_or_none(j.lower),
                        upper=_finite_or_none(j.upper),
                        velocity=j.velocity,
                        acceleration=j.acceleration,
                        jerk=_finite_or_none(j.jerk),
                    )
                    for j in chain.joints
                ],
            )
        )
    return entries
