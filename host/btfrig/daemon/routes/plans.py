"""Plans: made from a scheme and the daemon's rig file; previewed as JSON or a hemisphere PNG."""

from __future__ import annotations

from fastapi import APIRouter, Request, Response

from ..files import check_name
from ..models import PlanDetail, PlanInfo, PlanRequest
from ..plans import plan_captures
from ..errors import NotFound


def _load(request: Request, plan_id: str):
    check_name(plan_id, "plan")
    try:
        return request.app.state.daemon.plans.load(plan_id)
    except KeyError:
        raise NotFound(f"no plan {plan_id!r}") from None


def router(read, write) -> APIRouter:
    r = APIRouter(tags=["plans"])

    @r.post("", response_model=PlanInfo, status_code=201, dependencies=write,
            responses={422: {"description": "unknown scheme or policy, or a bad scheme sent in `schemes`"}})
    def create(body: PlanRequest, request: Request) -> dict:
        plan_id, plan = request.app.state.daemon.plans.create(body.scheme, body.policy, body.schemes)
        return {"id": plan_id, "summary": plan.summary()}

    @r.get("", response_model=list[str], dependencies=read)
    def list_plans(request: Request) -> list[str]:
        return request.app.state.daemon.plans.ids()

    @r.get("/{plan_id}", response_model=PlanDetail, dependencies=read)
    def detail(plan_id: str, request: Request) -> dict:
        plan = _load(request, plan_id)
        return {"id": plan_id, "summary": plan.summary(), "captures": plan_captures(plan)}

    @r.get("/{plan_id}/preview.png", dependencies=read, response_class=Response,
           responses={200: {"content": {"image/png": {}}}})
    def preview(plan_id: str, request: Request) -> Response:
        _load(request, plan_id)
        return Response(request.app.state.daemon.plans.preview_png(plan_id), media_type="image/png")

    return r
