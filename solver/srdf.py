"""A MoveIt SRDF's <disable_collisions link1 link2/> pairs, as allowed self collisions.

The document is parsed by defusedxml (no DTD, no entities). Each pair becomes
('<robot>/<link1>', '<robot>/<link2>'); pairs naming a link that has no body here (a Panda's
fingers, links outside the chain) match nothing: an SRDF describes the whole robot."""

from __future__ import annotations

from collections.abc import Sequence
from xml.etree.ElementTree import ParseError

from defusedxml import DefusedXmlException
from defusedxml.ElementTree import fromstring

from .errors import InvalidInput


def disabled_pairs(srdf: str, robot: str, loc: tuple) -> list[tuple[str, str]]:
    """The SRDF's disabled pairs, named '<robot>/<link>'; a 422 at `loc` if unreadable."""
    try:
        root = fromstring(srdf, forbid_dtd=True)
    except (ParseError, DefusedXmlException) as error:
        raise InvalidInput(loc, f"not a readable SRDF: {error}") from None
    if root.tag != "robot":
        raise InvalidInput(loc, f"an SRDF's root element is <robot>, not <{root.tag}>")
    pairs = []
    for element in root.iter("disable_collisions"):
        first, second = element.get("link1"), element.get("link2")
        if first and second:
            pairs.append((f"{robot}/{first}", f"{robot}/{second}"))
    return pairs


def srdf_allowed(srdfs: Sequence[tuple[str, str | None]]) -> list[tuple[str, str]]:
    """Per robot (its name, its SRDF or None), the disabled pairs (a pair naming no body
    here matches no pair the self-clearance measures)."""
    allowed = []
    for index, (robot, srdf) in enumerate(srdfs):
        if srdf is not None:
            allowed += disabled_pairs(srdf, robot, ("workcell", "robots", index, "srdf"))
    return allowed
