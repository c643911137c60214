"""GET /docs: Swagger UI on the service's OpenAPI document, from vendored assets
(service/apidocs, swagger-ui-dist from npm, pinned in scripts/vendor_docs.sh): it works on a
cell network with no way out. GET /problems/<kind>: the page each problem `type` names."""

from __future__ import annotations

import html
from http import HTTPStatus
from importlib import resources

from fastapi import APIRouter, HTTPException
from fastapi.openapi.docs import get_swagger_ui_html
from starlette.responses import FileResponse, HTMLResponse

from schemas.problem import PROBLEM_KINDS

ASSETS = {  # what /docs/assets/ serves, and its media type
    "swagger-ui-bundle.js": "text/javascript",
    "swagger-ui.css": "text/css",
    "favicon-32x32.png": "image/png",
}

router = APIRouter(include_in_schema=False)


@router.get("/docs")
def docs() -> HTMLResponse:
    # Relative URLs: the page works behind a path prefix too.
    return get_swagger_ui_html(
        openapi_url="openapi.json",
        title="Tandem API",
        swagger_js_url="docs/assets/swagger-ui-bundle.js",
        swagger_css_url="docs/assets/swagger-ui.css",
        swagger_favicon_url="docs/assets/favicon-32x32.png",
    )


@router.get("/docs/assets/{name}")
def asset(name: str) -> FileResponse:
    if name not in ASSETS:
        raise HTTPException(404, f"no docs asset {name!r}")
    path = resources.files("service") / "apidocs" / name
    return FileResponse(
        str(path), media_type=ASSETS[name], headers={"Cache-Control": "public, max-age=3600"}
    )


@router.get("/problems/{kind}")
def problem_kind(kind: str) -> HTMLResponse:
    """The page a problem's `type` (/problems/<kind>) names: its status and meaning."""
    if kind not in PROBLEM_KINDS:
        raise HTTPException(404, f"no problem kind {kind[:64]!r}; docs/api.md lists them")
    status, meaning = PROBLEM_KINDS[kind]
    return HTMLResponse(
        f"<!doctype html><title>{kind}</title><h1>{kind}</h1>"
        f"<p>HTTP {status} {HTTPStatus(status).phrase}</p><p>{html.escape(meaning)}</p>"
    )
