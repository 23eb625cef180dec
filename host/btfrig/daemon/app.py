"""The FastAPI application: the REST API under /api, the technician's page at /.

`create_app(daemon, token)` builds it around a `Daemon` (btfrig.daemon.service). Errors
follow one rule: what a client sent wrong is a 4xx that names the field or the thing
(422 for a bad body, 404 for what does not exist, 409 for a conflict, 401 without the
token); a 500 only ever means a bug of ours.
"""

from __future__ import annotations

from importlib import resources

from fastapi import Depends, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import FileResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

import btfrig
from btfrig.errors import BtfrigError, ConfigError

from .auth import TokenGuard
from .routes import calibrations, camera, datasets, events, meta, plans, rig, sessions, studies
from .models import Problem
from .errors import Conflict, NotFound
from .service import Daemon
from .studies import Studies

API_VERSION = "1"

# Every route may answer these; documenting them once keeps the schema honest for clients
# (and for schemathesis, which checks that no undocumented status code comes back).
COMMON_RESPONSES = {
    401: {"model": Problem, "description": "a mutating call without the daemon's bearer token"},
    404: {"model": Problem, "description": "no such plan, session, dataset, capture or file"},
    409: {"model": Problem, "description": "a conflict: a session runs, or the rig refused"},
}


def field_errors(field: str, reason: str, kind: str = "value_error") -> list[dict]:
    """One 422 body shape for every bad input: a list of {field, reason} (with FastAPI's
    loc/msg/type beside them, so it also fits the schema's HTTPValidationError)."""
    loc = ["body", *field.split(".")] if field else ["body"]
    return [{"field": field, "reason": reason, "loc": loc, "msg": reason, "type": kind}]


def create_app(daemon: Daemon, token: str) -> FastAPI:
    guard = TokenGuard(token)
    app = FastAPI(title="btfrig daemon", version=btfrig.__version__, responses=COMMON_RESPONSES,
                  description="Drive the BTF rig: bench moves, plans, capture sessions, datasets and "
                              "their live events. Mutating calls need `Authorization: Bearer TOKEN`.",
                  openapi_url="/api/openapi.json", docs_url="/api/docs", redoc_url=None)
    app.state.daemon = daemon
    app.state.guard = guard
    # (no daemon: scripts/write-openapi.py builds the app for its schema only)
    app.state.studies = Studies(data_dir=daemon.data_dir, hub=daemon.hub) if daemon is not None else None
    read = [Depends(guard.local_reads)]
    write = [Depends(guard.require_token)]
    app.include_router(meta.router(read), prefix="/api")
    app.include_router(rig.router(read, write), prefix="/api/rig")
    app.include_router(camera.router(read), prefix="/api/camera")
    app.include_router(plans.router(read, write), prefix="/api/plans")
    app.include_router(sessions.router(read, write), prefix="/api/sessions")
    app.include_router(sessions.prompts_router(write), prefix="/api/prompts")
    app.include_router(calibrations.router(read, write), prefix="/api/calibrations")
    app.include_router(calibrations.sim_router(write), prefix="/api/sim")
    app.include_router(datasets.router(read), prefix="/api/datasets")
    app.include_router(events.router(read), prefix="/api/events")
    app.include_router(studies.router(read, write), prefix="/api/studies")

    static = resources.files("btfrig.daemon") / "static"
    app.mount("/static", StaticFiles(directory=str(static)), name="static")

    @app.get("/", include_in_schema=False)
    def index() -> FileResponse:
        return FileResponse(str(static / "index.html"), media_type="text/html")

    @app.exception_handler(NotFound)
    async def not_found(_: Request, exc: NotFound) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(Conflict)
    async def conflict(_: Request, exc: Conflict) -> JSONResponse:
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(ConfigError)
    async def bad_config(_: Request, exc: ConfigError) -> JSONResponse:
        return JSONResponse({"detail": field_errors("", " ".join(str(exc).split()))}, status_code=422)

    @app.exception_handler(ValueError)
    async def bad_value(_: Request, exc: ValueError) -> JSONResponse:
        field = getattr(exc, "field", "")
        return JSONResponse({"detail": field_errors(field, str(exc))}, status_code=422)

    @app.exception_handler(StarletteHTTPException)
    async def http_error(request: Request, exc: StarletteHTTPException) -> JSONResponse:
        if exc.status_code == 400:  # a body that is not JSON at all: a bad body like any other
            return JSONResponse({"detail": field_errors("", f"the body is not valid JSON: {exc.detail}",
                                                        "json_invalid")}, status_code=422)
        return JSONResponse({"detail": exc.detail}, status_code=exc.status_code, headers=exc.headers)

    @app.exception_handler(BtfrigError)
    async def rig_refused(_: Request, exc: BtfrigError) -> JSONResponse:
        # The rig or a dataset refused what was asked (firmware error, link lost): the
        # request was well formed, the rig's state made it impossible.
        return JSONResponse({"detail": " ".join(str(exc).split())}, status_code=409)

    @app.exception_handler(RequestValidationError)
    async def bad_body(_: Request, exc: RequestValidationError) -> JSONResponse:
        errors = [{"field": ".".join(str(p) for p in e.get("loc", ()) if p != "body"), "reason": e.get("msg", ""),
                   "loc": list(e.get("loc", ())), "msg": e.get("msg", ""), "type": e.get("type", "")}
                  for e in exc.errors()]
        return JSONResponse({"detail": errors}, status_code=422)

    return app
