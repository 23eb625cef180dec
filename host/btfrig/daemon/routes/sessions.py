"""Sessions: create from a plan, start, pause, resume, abort, state; and operator prompts."""

from __future__ import annotations

from fastapi import APIRouter, Request

from ..files import check_name
from ..models import Accepted, CurrentSession, SessionRequest, SessionState

CONFLICT = {409: {"description": "another session is running, or this one is not in a state for that"}}
MISSING = {404: {"description": "no such session"}}


def router(read, write) -> APIRouter:
    r = APIRouter(tags=["sessions"])

    @r.post("", response_model=SessionState, status_code=201, dependencies=write, responses={**CONFLICT, **MISSING})
    def create(body: SessionRequest, request: Request) -> dict:
        d = request.app.state.daemon
        session_id = d.create_session(body.plan_id, body.name, process=body.process,
                                      calibration=body.calibration)
        return d.session_state(session_id, with_captures=False)

    @r.get("", response_model=list[str], dependencies=read)
    def list_sessions(request: Request) -> list[str]:
        return [p.name for p in request.app.state.daemon.datasets()]

    @r.get("/current", response_model=CurrentSession, dependencies=read)
    def current(request: Request) -> dict:
        d = request.app.state.daemon
        return {"session": d.current_session(), "resumable": d.resumable()}

    @r.get("/{session_id}", response_model=SessionState, dependencies=read, responses=MISSING)
    def state(session_id: str, request: Request) -> dict:
        return request.app.state.daemon.session_state(check_name(session_id, "session"))

    def verb(name: str, doc: str):
        @r.post(f"/{{session_id}}/{name}", response_model=Accepted, dependencies=write,
                responses={**CONFLICT, **MISSING}, summary=doc, name=f"session_{name}")
        def act(session_id: str, request: Request) -> dict:
            getattr(request.app.state.daemon, name)(check_name(session_id, "session"))
            return {"ok": True, "detail": f"{name} {session_id}"}

    verb("start", "Start a created session, or resume an unfinished one")
    verb("pause", "Pause after the capture under way")
    verb("resume", "Resume a paused or interrupted session")
    verb("abort", "End the session (its dataset stays valid and resumable)")
    return r


def prompts_router(write) -> APIRouter:
    r = APIRouter(tags=["prompts"])

    @r.post("/{prompt_id}/confirm", response_model=Accepted, dependencies=write,
            responses={404: {"description": "no such open prompt"}})
    def confirm(prompt_id: str, request: Request) -> dict:
        request.app.state.daemon.prompts.confirm(check_name(prompt_id, "prompt"))
        return {"ok": True, "detail": f"prompt {prompt_id} confirmed"}

    return r
