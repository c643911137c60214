"""GET /docs: Swagger UI on the service's OpenAPI document, from vendored assets
(service/apidocs, swagger-ui-dist from npm, pinned in scripts/vendor_docs.sh): it works on a
cell network with no way out."""

from __future__ import annotations

from importlib import resources

from fastapi import APIRouter, HTTPException
from fastapi.openapi.docs import get_swagger_ui_html
from starlette.responses import FileResponse, HTMLResponse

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
