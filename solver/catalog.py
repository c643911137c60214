"""Built-in robot models served by GET /v1/robots.

UR5 and Panda are example-robot-data's URDFs, copied verbatim into solver/models/ (a test
checks the copies against the installed package); the PUMA 560 is the standard-DH model of
Corke & Armstrong-Helouvry ("A search for consensus among model parameters reported for the
PUMA 560 robot", 1994), as in Corke's Robotics Toolbox.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import cache
from importlib import resources

from .chain import Chain, DHRow, chain_from_dh, chain_from_urdf
from .geometry import LinkGeometry, collision_geometry


@dataclass(frozen=True)
class CatalogModel:
    name: str
    description: str
    build: Callable[[], Chain]
    urdf: tuple[str, str, str] | None = None  # (file in solver/models, base_link, tip_link)


def model_urdf(filename: str) -> str:
    return resources.files("solver").joinpath("models", filename).read_text()


# Franka's published joint acceleration (rad/s^2) and jerk (rad/s^3) limits, which the URDF
# cannot carry.
PANDA_ACCELERATION = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
PANDA_JERK = 7500.0


def _with_jerk(chain: Chain, jerk: float) -> Chain:
    return replace(chain, joints=tuple(replace(joint, jerk=jerk) for joint in chain.joints))


_deg = math.radians
# (a, alpha, d, lower, upper) per link; velocity/acceleration are nominal values.
_PUMA560 = (
    (0.0, math.pi / 2, 0.0, _deg(-160), _deg(160)),
    (0.4318, 0.0, 0.0, _deg(-45), _deg(225)),
    (0.0203, -math.pi / 2, 0.15005, _deg(-225), _deg(45)),
    (0.0, math.pi / 2, 0.4318, _deg(-110), _deg(170)),
    (0.0, -math.pi / 2, 0.0, _deg(-100), _deg(100)),
    (0.0, 0.0, 0.0, _deg(-266), _deg(266)),
)
_PUMA560_VELOCITY = (2.0, 2.0, 2.0, 4.0, 4.0, 4.0)
_PUMA560_ACCELERATION = (5.0, 5.0, 5.0, 10.0, 10.0, 10.0)


def _puma560() -> Chain:
    rows = [
        DHRow(a, alpha, d, 0.0, "revolute", lo, hi, v, acc)
        for (a, alpha, d, lo, hi), v, acc in zip(_PUMA560, _PUMA560_VELOCITY, _PUMA560_ACCELERATION)
    ]
    return chain_from_dh(rows, "standard")


CATALOG: dict[str, CatalogModel] = {
    model.name: model
    for model in (
        CatalogModel(
            "ur5",
            "Universal Robots UR5 (example-robot-data ur5_robot.urdf, base_link to tool0)",
            lambda: chain_from_urdf(model_urdf("ur5_robot.urdf"), "base_link", "tool0"),
            ("ur5_robot.urdf", "base_link", "tool0"),
        ),
        CatalogModel(
            "panda",
            "Franka Emika Panda (example-robot-data panda.urdf, panda_link0 to the flange "
            "panda_link8)",
            lambda: _with_jerk(
                chain_from_urdf(
                    model_urdf("panda.urdf"), "panda_link0", "panda_link8", PANDA_ACCELERATION
                ),
                PANDA_JERK,
            ),
            ("panda.urdf", "panda_link0", "panda_link8"),
        ),
        CatalogModel(
            "puma560",
            "Unimation PUMA 560 in standard DH (Corke & Armstrong-Helouvry 1994)",
            _puma560,
        ),
    )
}


@cache
def catalog_chain(name: str) -> Chain:
    """The chain of a catalog model (built once; Chain is immutable)."""
    return CATALOG[name].build()


@cache
def catalog_geometry(name: str) -> tuple[LinkGeometry, ...]:
    """A catalog model's collision model from its URDF and vendored meshes (read once;
    the shapes are only read after); () for a DH model (capsules)."""
    source = CATALOG[name].urdf
    if source is None:
        return ()
    filename, base_link, tip_link = source
    return tuple(collision_geometry(model_urdf(filename), base_link, tip_link, {}, catalog=True))
