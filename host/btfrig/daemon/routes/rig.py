"""The rig at the bench: status, end-stops, home, move, shutter, light."""

from __future__ import annotations

from fastapi import APIRouter, Request

from ..models import Accepted, LightRequest, MoveRequest, RigStatus, ShutterReply

CONFLICT = {409: {"description": "a session is using the rig, or the rig refused"}}


def router(read, write) -> APIRouter:
    r = APIRouter(tags=["rig"])

    @r.get("", response_model=RigStatus, dependencies=read)
    def status(request: Request) -> dict:
        return request.app.state.daemon.rig_status()

    @r.get("/endstops", response_model=dict[str, bool | None], dependencies=read)
    def endstops(request: Request) -> dict:
        return {j["id"]: j["endstop"] for j in request.app.state.daemon.rig_status()["joints"]}

    @r.post("/home", response_model=Accepted, dependencies=write, responses=CONFLICT)
    def home(request: Request) -> dict:
        return request.app.state.daemon.home()

    @r.post("/move", response_model=Accepted, dependencies=write, responses=CONFLICT)
    def move(body: MoveRequest, request: Request) -> dict:
        return request.app.state.daemon.move(degrees=body.degrees, steps=body.steps)

    @r.post("/shutter", response_model=ShutterReply, dependencies=write, responses=CONFLICT)
    def shutter(request: Request) -> dict:
        return request.app.state.daemon.shutter()

    @r.post("/light", response_model=Accepted, dependencies=write, responses=CONFLICT)
    def light(body: LightRequest, request: Request) -> dict:
        return request.app.state.daemon.light(body.on)

    return r
