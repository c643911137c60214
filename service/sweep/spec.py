"""A sweep spec read and checked: its axes' values, the variants (their product, times the
modes) and each variant's request. Every error names the field and value, before anything
runs."""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pydantic
from scipy.spatial.transform import Rotation

from schemas import PlanRequest
from schemas.sweep import SweepSpec
from solver.admission import PlanLimits, prepare
from solver.errors import InvalidInput

MAX_VARIANTS = 100_000
MAX_SPEC_BYTES = 64 * 2**20
ANGLES = {"roll": 0, "pitch": 1, "yaw": 2}  # R = Rz(yaw) Ry(pitch) Rx(roll), as ROS's RPY


class SpecError(ValueError):
    """A sweep spec that cannot run; the message names the field and the value."""


@dataclass(frozen=True)
class Variant:
    index: int  # position in the product order (the axes in turn, then the modes)
    values: tuple[Any, ...]  # one per axis
    mode: str


@dataclass(frozen=True)
class Sweep:
    spec: SweepSpec
    axis_values: tuple[tuple[Any, ...], ...]
    modes: tuple[str, ...]
    fingerprint: str  # sha256 of the spec: --resume refuses another spec's results

    @property
    def paths(self) -> list[str]:
        return [axis.path for axis in self.spec.vary]

    @property
    def count(self) -> int:
        return math.prod(len(values) for values in self.axis_values) * len(self.modes)

    def variants(self) -> Iterator[Variant]:
        combinations = itertools.product(*self.axis_values, self.modes)
        for index, (*values, mode) in enumerate(combinations):
            yield Variant(index, tuple(values), mode)

    def variant(self, index: int) -> Variant:
        """The variant at index in the product order."""
        rest, digits = index, []
        for size in reversed([*map(len, self.axis_values), len(self.modes)]):
            rest, digit = divmod(rest, size)
            digits.append(digit)
        *positions, mode = reversed(digits)
        values = tuple(axis[k] for axis, k in zip(self.axis_values, positions))
        return Variant(index, values, self.modes[mode])

    def request(self, variant: Variant) -> dict[str, Any]:
        return variant_request(self.spec.request, self.paths, variant.values, variant.mode)


def variant_request(
    base: dict[str, Any], paths: list[str], values: tuple[Any, ...], mode: str
) -> dict[str, Any]:
    """The plan request (JSON document) of one variant: base with each path set, in mode."""
    document = copy.deepcopy(base)
    for path, value in zip(paths, values):
        assign(document, path, value)
    document["mode"] = mode
    return document


def _child(node: Any, key: str, path: str) -> Any:
    if isinstance(node, dict):
        return node.setdefault(key, {})
    if isinstance(node, list):
        return node[_list_index(node, key, path)]
    raise SpecError(f"{path!r}: {key!r} is inside a {type(node).__name__}, not an object")


def _list_index(node: list[Any], key: str, path: str) -> int:
    if key.isdigit():
        if int(key) >= len(node):
            raise SpecError(f"{path!r}: index {key} is past the list's {len(node)} items")
        return int(key)
    named = [i for i, item in enumerate(node) if isinstance(item, dict) and item.get("name") == key]
    if len(named) != 1:
        raise SpecError(f"{path!r}: {key!r} is not an index and names no item of the list")
    return named[0]


def assign(document: dict[str, Any], path: str, value: Any) -> None:
    """Set the field at path (dot-separated keys, list indices or names) to value; an
    orientation's roll, pitch or yaw sets that angle of it and keeps the other two."""
    keys = path.split(".")
    if "" in keys:
        raise SpecError(f"{path!r}: an empty key")
    node: Any = document
    for key in keys[:-1]:
        node = _child(node, key, path)
    last = keys[-1]
    if last in ANGLES and keys[-2:-1] == ["orientation"] and isinstance(node, dict):
        _set_angle(node, ANGLES[last], value, path)
    elif isinstance(node, dict):
        node[last] = value
    elif isinstance(node, list):
        node[_list_index(node, last, path)] = value
    else:
        raise SpecError(f"{path!r}: {last!r} is inside a {type(node).__name__}, not an object")


def _set_angle(quaternion: dict[str, Any], axis: int, angle: Any, path: str) -> None:
    if isinstance(angle, bool) or not isinstance(angle, int | float) or not math.isfinite(angle):
        raise SpecError(f"{path!r}: an angle is a finite number of radians, not {angle!r}")
    xyzw = [quaternion.get(name, 0.0 if name != "w" else 1.0) for name in "xyzw"]
    if not all(isinstance(c, int | float) and not isinstance(c, bool) for c in xyzw):
        raise SpecError(f"{path!r}: the orientation is not a quaternion of numbers")
    if not any(xyzw):
        raise SpecError(f"{path!r}: the orientation is the zero quaternion")
    rpy = Rotation.from_quat(xyzw).as_euler("xyz")
    rpy[axis] = angle
    quaternion.clear()
    quaternion.update(zip("xyzw", Rotation.from_euler("xyz", rpy).as_quat().tolist()))


def _axis_values(spec: SweepSpec) -> tuple[tuple[Any, ...], ...]:
    axes = []
    for i, axis in enumerate(spec.vary):
        if axis.range is not None:
            lo, hi, n = axis.range
            values: list[Any] = np.linspace(lo, hi, n).tolist()
        else:
            values = list(axis.values or [])
        seen = set()
        for value in values:
            key = json.dumps(value, sort_keys=True)
            if key in seen:
                raise SpecError(f"vary[{i}] ({axis.path}): the value {key} is given twice")
            seen.add(key)
        axes.append(tuple(values))
    return tuple(axes)


def _check_paths(spec: SweepSpec) -> None:
    paths = [axis.path for axis in spec.vary]
    for i, path in enumerate(paths):
        if path == "mode":
            raise SpecError(f"vary[{i}].path: 'mode' is varied by modes, not by a path")
        if path in paths[:i]:
            raise SpecError(f"vary[{i}].path: {path!r} is varied twice")


def validation_message(error: pydantic.ValidationError) -> str:
    first = error.errors(include_url=False)[0]
    where = ".".join(str(part) for part in first["loc"])
    more = f" (and {error.error_count() - 1} more)" if error.error_count() > 1 else ""
    return f"{where + ': ' if where else ''}{first['msg']}{more}"


def _check_values(spec: SweepSpec, axis_values: tuple[tuple[Any, ...], ...]) -> None:
    """Each value of each axis, set alone in the request, must give a valid request."""
    paths = [axis.path for axis in spec.vary]
    for i, (path, values) in enumerate(zip(paths, axis_values)):
        for value in values:
            try:
                document = copy.deepcopy(spec.request)
                assign(document, path, value)
                PlanRequest.model_validate(document)
            except SpecError as error:
                raise SpecError(f"vary[{i}].path {error}") from None
            except pydantic.ValidationError as error:
                raise SpecError(
                    f"vary[{i}] ({path} = {json.dumps(value)}): the request is invalid at "
                    f"{validation_message(error)}"
                ) from None


def check_spec(spec: SweepSpec, limits: PlanLimits, max_variants: int = MAX_VARIANTS) -> Sweep:
    """The sweep of a parsed spec, or SpecError naming what is wrong."""
    try:
        base = PlanRequest.model_validate(spec.request)
        prepare(base, limits)
    except pydantic.ValidationError as error:
        raise SpecError(f"request: invalid at {validation_message(error)}") from None
    except InvalidInput as error:
        raise SpecError(f"request: {error}") from None
    _check_paths(spec)
    axis_values = _axis_values(spec)
    modes = tuple(dict.fromkeys(spec.modes or [base.mode]))
    count = math.prod(len(values) for values in axis_values) * len(modes)
    if count > max_variants:
        sizes = " x ".join(str(len(values)) for values in axis_values)
        raise SpecError(
            f"vary: {sizes} values x {len(modes)} modes = {count} variants, over the "
            f"{max_variants} a sweep may plan (--max-variants)"
        )
    _check_values(spec, axis_values)
    canonical = json.dumps(spec.model_dump(mode="json"), sort_keys=True).encode()
    return Sweep(spec, axis_values, modes, hashlib.sha256(canonical).hexdigest())


def load_spec(path: Path, limits: PlanLimits, max_variants: int = MAX_VARIANTS) -> Sweep:
    try:
        with path.open("rb") as file:
            text = file.read(MAX_SPEC_BYTES + 1)
    except OSError as error:
        raise SpecError(f"{path}: {error.strerror}") from None
    if len(text) > MAX_SPEC_BYTES:
        raise SpecError(f"{path}: over {MAX_SPEC_BYTES // 2**20} MiB; a spec is a request and axes")
    try:
        spec = SweepSpec.model_validate_json(text)
    except pydantic.ValidationError as error:
        raise SpecError(f"{path}: {validation_message(error)}") from None
    return check_spec(spec, limits, max_variants)
