"""``/docs``: Swagger UI served from the installed ``swagger-ui-bundle`` package (no CDN, no inline
script, so the page keeps the server's Content-Security-Policy). That Swagger UI (4.x) reads
OpenAPI 3.0, and FastAPI writes 3.1: the page is given ``/docs/openapi.json``, the same document
written as 3.0 (``nullable`` instead of a ``null`` type). ``/openapi.json`` is the document itself."""

from __future__ import annotations

import copy
from typing import Any

from fastapi import FastAPI
from fastapi.responses import HTMLResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

_HTML = """<!doctype html>
<html lang="en"><head><meta charset="utf-8"><title>kneetrack API</title>
<link rel="stylesheet" href="/docs/assets/swagger-ui.css"></head>
<body><div id="swagger-ui"></div>
<script src="/docs/assets/swagger-ui-bundle.js"></script>
<script src="/docs/init.js"></script></body></html>
"""
_INIT = """window.ui = SwaggerUIBundle({url: "/docs/openapi.json", dom_id: "#swagger-ui", deepLinking: true,
  presets: [SwaggerUIBundle.presets.apis], layout: "BaseLayout"});
"""
_NULL = {"type": "null"}


def openapi_30(doc: dict[str, Any]) -> dict[str, Any]:
    """``doc`` (OpenAPI 3.1 as FastAPI writes it) as OpenAPI 3.0."""
    out = _downgrade(copy.deepcopy(doc))
    out["openapi"] = "3.0.3"
    return out


def _downgrade(node: Any) -> Any:
    if isinstance(node, list):
        return [_downgrade(x) for x in node]
    if not isinstance(node, dict):
        return node
    for key in ("anyOf", "oneOf"):
        options = node.get(key)
        if isinstance(options, list) and _NULL in options:
            rest = [o for o in options if o != _NULL]
            node["nullable"] = True
            if len(rest) == 1 and "$ref" not in rest[0]:
                del node[key]
                node.update(rest[0])
            elif len(rest) == 1:
                del node[key]
                node["allOf"] = rest
            else:
                node[key] = rest
    if isinstance(node.get("type"), list):
        types = [t for t in node["type"] if t != "null"]
        node["nullable"] = node.get("nullable", False) or len(types) < len(node["type"])
        node["type"] = types[0] if types else "string"
    if "const" in node:
        node["enum"] = [node.pop("const")]
    if isinstance(node.get("examples"), list):  # a schema's examples (a media type's are a map)
        examples = node.pop("examples")
        if examples:
            node["example"] = examples[0]
    return {k: _downgrade(v) for k, v in node.items()}


def install(app: FastAPI) -> None:
    from swagger_ui_bundle import swagger_ui_path

    app.mount("/docs/assets", StaticFiles(directory=swagger_ui_path), name="swagger-ui")

    @app.get("/docs", include_in_schema=False)
    def docs_page():
        return HTMLResponse(_HTML)

    @app.get("/docs/init.js", include_in_schema=False)
    def docs_init():
        return Response(_INIT, media_type="application/javascript")

    @app.get("/docs/openapi.json", include_in_schema=False)
    def docs_openapi():
        return JSONResponse(openapi_30(app.openapi()))
