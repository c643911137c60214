"""Prove that every runtime dependency, at its requirements/runtime.txt pin (the hashed lock), has a wheel on PyPI for
Linux x86-64, Linux aarch64 and macOS arm64, each under CPython 3.11, 3.12 and 3.13.

The runtime closure is what `pip install .` installs (no extras): pyproject's
[project].dependencies, followed through each installed distribution's Requires-Dist with the
markers evaluated for the TARGET (so a darwin- or aarch64-only dependency counts only there),
then through each downloaded wheel's own Requires-Dist. The wheels are fetched with
`pip download --no-deps --only-binary=:all: --platform <tags> --python-version X.Y
--implementation cp --abi cpXY --abi abi3 --abi none` from PyPI alone (`--isolated`, so this
machine's find-links and extra indexes cannot stand in for PyPI) into a temp dir removed at the
end: one call per target for the whole closure, and one call per (package, target) wherever that
fails (or always, with --one-by-one). For each missing wheel, the newest version within the
requirers' range that has one is looked up, so the lock can move.

Run: make wheels-check   (or: .venv/bin/python scripts/wheels_check.py [-j 6] [--one-by-one])
Exit status 0 only when no wheel is missing.
"""

from __future__ import annotations

import argparse
import email.parser
import importlib.metadata
import itertools
import os
import shutil
import subprocess
import sys
import tempfile
import time
import tomllib
import zipfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

from packaging.requirements import Requirement
from packaging.specifiers import SpecifierSet
from packaging.tags import Tag
from packaging.utils import NormalizedName, canonicalize_name, parse_wheel_filename
from packaging.version import Version

ROOT = Path(__file__).resolve().parent.parent
PYTHONS = ("3.11", "3.12", "3.13")
MACOS = tuple(f"macosx_{major}_0_arm64" for major in range(11, 16))
LEGACY_MANYLINUX = {"manylinux2014": (2, 17), "manylinux2010": (2, 12), "manylinux1": (2, 5)}


@dataclass(frozen=True)
class Platform:
    name: str
    arch: str
    tags: tuple[str, ...]
    marker_env: dict[str, str] = field(compare=False)


def platforms(max_glibc: int) -> list[Platform]:
    def manylinux(arch: str) -> tuple[str, ...]:
        # pip adds manylinux2010 and manylinux1 to manylinux2014 by itself, nothing to the rest.
        newer = tuple(f"manylinux_2_{minor}_{arch}" for minor in range(17, max_glibc + 1))
        return (f"manylinux2014_{arch}", *newer)

    linux = {"sys_platform": "linux", "platform_system": "Linux", "os_name": "posix"}
    darwin = {"sys_platform": "darwin", "platform_system": "Darwin", "os_name": "posix"}
    return [
        Platform("linux-x86_64", "x86_64", manylinux("x86_64"), linux),
        Platform("linux-aarch64", "aarch64", manylinux("aarch64"), linux),
        Platform("macos-arm64", "arm64", MACOS, darwin),
    ]


@dataclass(frozen=True)
class Target:
    platform: Platform
    python: str

    @property
    def label(self) -> str:
        return f"{self.platform.name} {self.python}"

    @property
    def abi(self) -> str:
        return "cp" + self.python.replace(".", "")

    def marker_env(self) -> dict[str, str]:
        full = f"{self.python}.0"
        return {
            **self.platform.marker_env,
            "platform_machine": self.platform.arch,
            "python_version": self.python,
            "python_full_version": full,
            "implementation_name": "cpython",
            "implementation_version": full,
            "platform_python_implementation": "CPython",
            "platform_release": "",
            "platform_version": "",
            "extra": "",  # no extras: `extra == "..."` requirements drop out
        }


Key = tuple[Target, NormalizedName]


@dataclass
class Need:
    """One package in one target's closure: the ranges asked of it, and by whom."""

    spec: SpecifierSet = field(default_factory=SpecifierSet)
    extras: set[str] = field(default_factory=set)  # what its requirers ask of it
    required_by: set[str] = field(default_factory=set)


@dataclass
class Result:
    status: str  # "ok", "MISSING" or "ERROR"
    cell: str
    filename: str = ""
    requires: list[str] = field(default_factory=list)
    detail: str = ""


def read_lock(path: Path) -> dict[NormalizedName, str]:
    pins: dict[NormalizedName, str] = {}
    for line in path.read_text().splitlines():
        line = line.split("#", 1)[0].split(";", 1)[0].strip().removesuffix("\\").strip()
        if "==" in line and not line.startswith("-"):
            name, version = line.split("==", 1)
            pins[canonicalize_name(name.split("[")[0].strip())] = version.strip()
    return pins


def installed_requires(name: str) -> list[str] | None:
    try:
        return importlib.metadata.distribution(name).requires or []
    except importlib.metadata.PackageNotFoundError:
        return None


def expand(
    closure: dict[NormalizedName, Need],
    reqs: list[str],
    parent: str,
    extras: set[str],
    target: Target,
    local: bool,
) -> None:
    """Add to target's closure the reqs of parent (asked for with extras) whose markers hold
    there; with local, follow what is installed here through its Requires-Dist."""
    env = target.marker_env()
    stack = [(r, parent, extras) for r in reqs]
    while stack:
        text, by, active = stack.pop()
        req = Requirement(text)
        marker = req.marker
        if marker is not None and not any(
            marker.evaluate({**env, "extra": e}) for e in {"", *active}
        ):
            continue
        name = canonicalize_name(req.name)
        new = name not in closure
        need = closure.setdefault(name, Need())
        added = req.extras - need.extras
        need.extras |= added
        need.spec &= req.specifier
        need.required_by.add(by)
        requires = installed_requires(name) if local and (new or added) else None
        stack.extend((r, name, need.extras) for r in requires or [])


def short_tag(filename: str, platform: Platform) -> str:
    """cp313-manylinux_2_28 / abi3-macosx_11_0 / none-manylinux_2_17 / py3-none-any."""
    tags = parse_wheel_filename(filename)[3]
    usable = [t for t in tags if t.platform in platform.tags or t.platform == "any"] or list(tags)

    def preference(t: Tag) -> tuple[bool, bool, str]:
        # The PEP 600 spelling (manylinux_2_17) before its alias (manylinux2014), py3 before py2.
        return t.platform.startswith("manylinux20"), t.interpreter == "py2", str(t)

    tag = min(usable, key=preference)
    plat = tag.platform.removesuffix(f"_{platform.arch}")
    if tag.platform == "any":
        return f"{tag.interpreter}-none-any"
    if tag.abi in ("abi3", "none"):
        return f"{tag.abi}-{plat}"
    return f"{tag.interpreter}-{plat}"


def wheel_requires(path: Path) -> list[str]:
    with zipfile.ZipFile(path) as whl:
        meta = next(
            n for n in whl.namelist() if n.count("/") == 1 and n.endswith(".dist-info/METADATA")
        )
        message = email.parser.BytesParser().parsebytes(whl.read(meta), headersonly=True)
    return message.get_all("Requires-Dist") or []


class Pip:
    """`pip download` for one target, into a directory of its own, emptied after each call."""

    def __init__(self, args: argparse.Namespace, workdir: Path) -> None:
        self.args = args
        self.workdir = workdir
        self.calls = itertools.count(1)

    def download(self, target: Target, requirements: list[str]) -> tuple[str, str, list[Result]]:
        """(status, pip's last words, a Result per wheel fetched)."""
        next(self.calls)
        dest = Path(tempfile.mkdtemp(dir=self.workdir))
        cmd = [sys.executable, "-m", "pip", "download", "--isolated", "--quiet",
               "--disable-pip-version-check", "--no-cache-dir", "--no-deps",
               "--only-binary=:all:", "--index-url", self.args.index_url, "--dest", str(dest),
               "--python-version", target.python, "--implementation", "cp",
               "--abi", target.abi, "--abi", "abi3", "--abi", "none"]  # fmt: skip
        for tag in target.platform.tags:
            cmd += ["--platform", tag]
        if os.environ.get("PIP_CERT"):  # --isolated ignores the environment
            cmd += ["--cert", os.environ["PIP_CERT"]]
        try:
            proc = subprocess.run(
                cmd + requirements, capture_output=True, text=True, timeout=self.args.timeout
            )
            wheels = [
                Result("ok", short_tag(w.name, target.platform), w.name, wheel_requires(w))
                for w in sorted(dest.glob("*.whl"))
            ]
        except subprocess.TimeoutExpired:
            return "ERROR", f"no answer in {self.args.timeout:.0f} s", []
        finally:
            shutil.rmtree(dest, ignore_errors=True)
        err = proc.stderr.strip()
        last = err.splitlines()[-1] if err else f"pip exited {proc.returncode}"
        if proc.returncode == 0:
            return "ok", "", wheels
        if "No matching distribution" in err or "Could not find a version" in err:
            return "MISSING", last, wheels
        return "ERROR", last, wheels


def resolve(
    pool: ThreadPoolExecutor, pip: Pip, asks: dict[Key, str], one_by_one: bool
) -> dict[Key, Result]:
    """A Result for each (target, package) -> requirement: first one pip call per target, then
    one per pair for the targets whose call did not bring every wheel."""
    results: dict[Key, Result] = {}
    singles = sorted(asks, key=lambda k: (k[1], k[0].label))
    if not one_by_one:
        by_target: dict[Target, list[Key]] = {}
        for key in asks:
            by_target.setdefault(key[0], []).append(key)
        batches = list(by_target.values())
        calls = [(keys[0][0], [asks[k] for k in keys]) for keys in batches]
        for keys, (status, _, wheels) in zip(batches, pool.map(lambda c: pip.download(*c), calls)):
            got = {canonicalize_name(parse_wheel_filename(r.filename)[0]): r for r in wheels}
            if status == "ok" and all(name in got for _, name in keys):
                results.update({k: got[k[1]] for k in keys})
        singles = [k for k in singles if k not in results]

    def single(key: Key) -> Result:
        status, detail, wheels = pip.download(key[0], [asks[key]])
        if status == "ok" and wheels:
            return wheels[0]
        return Result(status if status != "ok" else "ERROR", status, detail=detail or "no wheel")

    results.update(zip(singles, pool.map(single, singles)))
    return results


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-j", "--jobs", type=int, default=6, help="parallel pip calls (6)")
    parser.add_argument("--timeout", type=float, default=300, help="seconds per pip call (300)")
    parser.add_argument(
        "--max-glibc",
        type=int,
        default=39,
        metavar="MINOR",
        help="the newest manylinux_2_MINOR tag accepted (39)",
    )
    parser.add_argument("--index-url", default="https://pypi.org/simple")
    parser.add_argument(
        "--one-by-one", action="store_true", help="one pip call per (package, target)"
    )
    parser.add_argument(
        "--no-alternatives", action="store_true", help="no search for other versions if missing"
    )
    args = parser.parse_args()
    started = time.monotonic()

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    pins = read_lock(ROOT / "requirements" / "runtime.txt")
    targets = [Target(p, py) for p in platforms(args.max_glibc) for py in PYTHONS]
    closures: dict[Target, dict[NormalizedName, Need]] = {t: {} for t in targets}
    for t in targets:
        # The project's own extras are not installed; its dependencies' asked-for ones are.
        expand(closures[t], project["dependencies"], "pyproject", set(), t, local=True)

    def requirement(key: Key) -> str:
        # The lock's pin; what the lock lacks, pip takes at its newest within the ranges asked.
        target, name = key
        return f"{name}=={pins[name]}" if name in pins else f"{name}{closures[target][name].spec}"

    workdir = Path(tempfile.mkdtemp(prefix="wheels-check-"))
    pip = Pip(args, workdir)
    results: dict[Key, Result] = {}
    alternatives: dict[Key, Result] = {}
    try:
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            # Waves: a wheel's own Requires-Dist may name what no installed distribution does.
            while pending := [
                (t, n) for t in targets for n in closures[t] if (t, n) not in results
            ]:
                asks = {k: requirement(k) for k in pending}
                results.update(resolve(pool, pip, asks, args.one_by_one))
                for (t, n), r in results.items():  # again for all: extras may have been added
                    expand(closures[t], r.requires, n, closures[t][n].extras, t, local=False)
            missing = sorted(
                (k for k, r in results.items() if r.status != "ok"),
                key=lambda k: (k[1], k[0].label),
            )
            if missing and not args.no_alternatives:
                asks = {(t, n): f"{n}{closures[t][n].spec}" for t, n in missing}
                alternatives = resolve(pool, pip, asks, one_by_one=True)
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    elapsed = time.monotonic() - started

    names = sorted({name for c in closures.values() for name in c})
    labels = {n: f"{n}=={pins[n]}" if n in pins else f"{n} (unlocked)*" for n in names}
    print_table(names, labels, targets, results)
    for name in (n for n in names if n not in pins):
        found = {
            str(parse_wheel_filename(r.filename)[1])
            for (_, n), r in results.items()
            if n == name and r.status == "ok"
        }
        try:
            here = f"; {importlib.metadata.version(name)} is installed here"
        except importlib.metadata.PackageNotFoundError:
            here = ""
        newest = ", ".join(sorted(found))
        print(f"* not in requirements/runtime.txt: {name}, checked at its newest: {newest}{here}")
    outside = {
        f"note: {name}=={pins[name]} is outside {need.spec}, asked by {sorted(need.required_by)}"
        for c in closures.values()
        for name, need in c.items()
        if name in pins and not need.spec.contains(Version(pins[name]), prereleases=True)
    }
    print(*sorted(outside), sep="\n", end="\n" if outside else "")
    print_glibc_floor(results)
    print(f"({next(pip.calls) - 1} pip calls, {elapsed:.0f} s, {args.jobs} workers)")

    if not missing:
        print(f"{len(names)} packages x {len(targets)} targets: all wheels present")
        return 0
    print(f"{len(missing)} of {len(results)} (package, target) pairs lack a wheel:")
    for key in missing:
        target, name = key
        need = closures[target][name]
        print(f"  {labels[name]} on {target.label}: {results[key].detail}")
        alt = alternatives.get(key)
        if alt is None:
            continue
        within = f"{name}{need.spec} (asked by {', '.join(sorted(need.required_by))})"
        if alt.status != "ok":
            print(f"    no version in {within} has one")
            continue
        version = parse_wheel_filename(alt.filename)[1]
        side = ""
        if name in pins:
            side = ", newer than the pin" if version > Version(pins[name]) else ", not newer"
        print(f"    newest in {within} with one: {version} ({alt.cell}{side})")
    return 1


def print_table(
    names: list[NormalizedName],
    labels: dict[NormalizedName, str],
    targets: list[Target],
    results: dict[Key, Result],
) -> None:
    """Rows: packages; columns: targets; "-" where the package's marker leaves it out."""
    head = [["package", *(t.platform.name for t in targets)], ["", *(t.abi for t in targets)]]
    rows = [[labels[n], *(r.cell if (r := results.get((t, n))) else "-" for t in targets)]
            for n in names]  # fmt: skip
    widths = [max(len(row[i]) for row in head + rows) for i in range(len(head[0]))]
    for row in [*head, ["-" * w for w in widths], *rows]:
        print("  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())


def print_glibc_floor(results: dict[Key, Result]) -> None:
    """The newest glibc a chosen Linux wheel needs: the oldest distribution all of them run on."""
    for arch in ("x86_64", "aarch64"):
        floors: dict[tuple[int, int], set[str]] = {}
        for (t, name), r in results.items():
            if r.status != "ok" or t.platform.arch != arch:
                continue
            needs: list[tuple[int, int]] = []  # a wheel runs where any of its tags does
            for tag in parse_wheel_filename(r.filename)[3]:
                plat = tag.platform.removesuffix(f"_{arch}")
                if plat.startswith("manylinux_"):
                    needs.append((int(plat.split("_")[1]), int(plat.split("_")[2])))
                elif plat in LEGACY_MANYLINUX:
                    needs.append(LEGACY_MANYLINUX[plat])
            if needs:
                floors.setdefault(min(needs), set()).add(name)
        if floors:
            glibc, by = max(floors.items())
            few = ", ".join(sorted(by)[:4]) + (f" and {len(by) - 4} more" if len(by) > 4 else "")
            print(f"glibc needed on linux-{arch}: >= {glibc[0]}.{glibc[1]} (by {few})")


if __name__ == "__main__":
    sys.exit(main())
