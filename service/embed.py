"""A self-contained viewer page of one result (`tandem-plan --html`): the page, its scripts,
its style, the scene and the trajectory in one HTML file, the catalog meshes as data: URLs.
It opens from disk with no service and no network."""

from __future__ import annotations

import base64
import json
from importlib import resources
from pathlib import Path

import schemas
from schemas.scene import Scene


def viewer_folder() -> Path:
    """The page, its script and style, and the vendored three.js bundle (service/viewer)."""
    return Path(str(resources.files("service").joinpath("viewer")))


def _script(text: str) -> str:
    return "<script>" + text.replace("</script", "<\\/script") + "</script>"


def _models_folder() -> Path:
    return Path(str(resources.files("solver").joinpath("models")))


def _inline_meshes(scene: Scene) -> None:
    """The served catalog meshes (viewer/meshes/...) as data: URLs."""
    models = _models_folder()
    for robot in scene.robots:
        for mesh in robot.meshes.values():
            if mesh.url.startswith("viewer/meshes/"):
                data = (models / mesh.url.removeprefix("viewer/meshes/")).read_bytes()
                mesh.url = "data:application/octet-stream;base64," + base64.b64encode(data).decode()


def standalone_html(
    request: schemas.PlanRequest, trajectory: schemas.Trajectory | None, scene: Scene
) -> str:
    folder = viewer_folder()
    _inline_meshes(scene)
    embedded = {
        "request": json.loads(request.model_dump_json(exclude_defaults=True)),
        "trajectory": None if trajectory is None else json.loads(trajectory.model_dump_json()),
        "scene": json.loads(scene.model_dump_json()),
    }
    data = json.dumps(embedded, separators=(",", ":")).replace("<", "\\u003c")
    page = (folder / "index.html").read_text()
    replacements = {
        '<link rel="stylesheet" href="viewer/assets/viewer.css">': "<style>"
        + (folder / "viewer.css").read_text()
        + "</style>",
        '<script src="viewer/assets/tandem-three.js"></script>': _script(
            (folder / "vendor" / "tandem-three.js").read_text()
        ),
        '<script src="viewer/assets/viewer.js"></script>': _script(
            f"window.TANDEM_EMBEDDED = {data};\n" + (folder / "viewer.js").read_text()
        ),
    }
    for tag, inline in replacements.items():
        if tag not in page:
            raise RuntimeError(f"viewer page lacks {tag}")
        page = page.replace(tag, inline)
    return page
