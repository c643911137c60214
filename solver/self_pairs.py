"""Which of an arm's own body pairs self-clearance measures, the way MoveIt's setup assistant
builds its disabled-collision list.

Of the pairs of one arm's bodies, these are left out:
- adjacent: links one joint apart (and bodies of one link), which touch at their joint;
- allowed: named in workcell.allowed_collisions;
- default: touching at the home configuration (a model's links drawn overlapping);
- never: no closer than NEVER_MARGIN in any of a fixed set of random configurations
  within the joint limits, on the exact shapes (as MoveIt: they cannot collide). Every
  other pair keeps the clearance.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from typing import TYPE_CHECKING

import coal
import numpy as np
import pinocchio as pin

from .errors import NO_DEADLINE, Deadline, InvalidInput
from .spheres import pair_index, sphere_gaps
from .workcell import SHARED

if TYPE_CHECKING:
    from .clearance import Clearance, SelfCheck

SAMPLES = 1000  # random configurations per workcell (both arms at once)
NEVER_MARGIN = 0.01  # m: "never" means never within this in any sample
SEED = 20261215  # fixed: one workcell always gets the same pairs


def check_allowed(names: Sequence[str], allowed: Sequence[tuple[str, str]]) -> None:
    """Each allowed pair names two bodies of one arm (422 naming the entry otherwise)."""
    arm_of = {name: name.split("/", 1)[0] for name in names}
    for k, pair in enumerate(allowed):
        for side, name in enumerate(pair):
            if name not in arm_of:
                known = ", ".join(sorted(set(names)))
                raise InvalidInput(
                    ("workcell", "allowed_collisions", k, side),
                    f"no body named {name!r}; the bodies are {known}",
                )
        arms = {arm_of[pair[0]], arm_of[pair[1]]} - {"shared"}  # a torso is both arms'
        if len(arms) > 1:
            raise InvalidInput(
                ("workcell", "allowed_collisions", k),
                "both bodies must belong to one arm (self pairs only)",
            )


def choose_self_pairs(
    clearance: Clearance, check: SelfCheck, deadline: Deadline = NO_DEADLINE
) -> tuple[list[tuple[int, int]], dict[str, int]]:
    """The self pairs to measure (indices into clearance.links), and how many candidates
    each rule left out."""
    bodies = clearance.links
    allowed = {frozenset(pair) for pair in check.allowed}
    exempt: Counter[str] = Counter()
    candidates = []
    for i, a in enumerate(bodies):
        for j in range(i + 1, len(bodies)):
            b = bodies[j]
            if a.arm != b.arm and SHARED not in (a.arm, b.arm):  # the torso is both arms'
                continue
            if abs(a.link - b.link) <= 1:
                exempt["adjacent"] += 1
            elif frozenset((a.name, b.name)) in allowed:
                exempt["allowed"] += 1
            else:
                candidates.append((i, j))
    wc = clearance.workcell
    pin.forwardKinematics(wc.model, wc.data, wc.home())
    at_home = clearance._pair_distances(candidates, deadline)
    touching = {p for p, d in zip(candidates, at_home) if d <= 0.0}
    exempt["default"] += len(touching)
    candidates = [pair for pair in candidates if pair not in touching]
    close = _ever_close(clearance, candidates, NEVER_MARGIN, deadline)
    exempt["never"] += int((~close).sum())
    return [pair for pair, kept in zip(candidates, close) if kept], dict(exempt)


def _ever_close(
    clearance: Clearance, pairs: list[tuple[int, int]], within: float, deadline: Deadline
) -> np.ndarray:
    """Per pair, whether it came closer than `within` in one of SAMPLES random
    configurations (bounding spheres first, then the hulls, then coal's contact test on the
    exact shapes with `within` as its security margin)."""
    close = np.zeros(len(pairs), dtype=bool)
    if not pairs:
        return close
    wc = clearance.workcell
    lower = np.where(np.isfinite(wc.lower), wc.lower, -np.pi)
    upper = np.where(np.isfinite(wc.upper), wc.upper, np.pi)
    rng = np.random.default_rng(SEED)
    first, second = pair_index(pairs)
    extent = clearance._link_extent
    for sample, q in enumerate(rng.uniform(lower, upper, size=(SAMPLES, wc.dof))):
        if sample % 32 == 0:
            deadline.check()
        pin.forwardKinematics(wc.model, wc.data, q)
        placements, centers = clearance._placements()
        bounds = sphere_gaps(centers, extent, centers, extent, first, second)
        for n, k in enumerate(np.flatnonzero(~close & (bounds < within))):
            if n % 256 == 255:
                deadline.check()
            i, j = pairs[k]
            a, b = clearance.links[i], clearance.links[j]
            tf_a, tf_b = _transform(placements[i]), _transform(placements[j])
            if clearance._distance(a, tf_a, b, tf_b)[0] < within:  # hulls, then the meshes
                close[k] = clearance.penetration(a, tf_a, b, tf_b, within) < 0.0
        if close.all():
            break
    return close


def _transform(placement: np.ndarray) -> coal.Transform3s:
    return coal.Transform3s(placement[:3, :3], placement[:3, 3])
