"""Calibrations: start one (it asks for its targets through prompts), follow it, abort it;
and, on a simulated rig, the scene its camera shows (the target "placed")."""

from __future__ import annotations

from fastapi import APIRouter, Request

from ..files import check_name
from ..models import Accepted, CalibrationRequest, CalibrationState, CurrentCalibration, SceneRequest, SimFaultRequest

CONFLICT = {409: {"description": "a session or another calibration is using the rig, or colour before flat"}}
MISSING = {404: {"description": "no such calibration in this daemon"}}


def router(read, write) -> APIRouter:
    r = APIRouter(tags=["calibrations"])

    @r.post("", response_model=CalibrationState, status_code=201, dependencies=write, responses=CONFLICT)
    def start(body: CalibrationRequest, request: Request) -> dict:
        return request.app.state.daemon.calibrations.start(body.kind, body.name, light_deg=body.light_deg,
                                                           shots=body.shots)

    @r.get("", response_model=list[str], dependencies=read)
    def listing(request: Request) -> list[str]:
        return request.app.state.daemon.calibrations.listing()

    @r.get("/current", response_model=CurrentCalibration, dependencies=read)
    def current(request: Request) -> dict:
        return {"calibration": request.app.state.daemon.calibrations.state()}

    @r.get("/{calibration_id}", response_model=CalibrationState, dependencies=read, responses=MISSING)
    def state(calibration_id: str, request: Request) -> dict:
        return request.app.state.daemon.calibrations.state(check_name(calibration_id, "calibration"))

    @r.post("/{calibration_id}/abort", response_model=Accepted, dependencies=write, responses={**CONFLICT, **MISSING})
    def abort(calibration_id: str, request: Request) -> dict:
        request.app.state.daemon.calibrations.abort(check_name(calibration_id, "calibration"))
        return {"ok": True, "detail": f"abort {calibration_id}"}

    return r


def sim_router(write) -> APIRouter:
    r = APIRouter(tags=["simulator"])

    @r.post("/scene", response_model=Accepted, dependencies=write,
            responses={409: {"description": "the device is not a simulator, or a session is using the rig"}})
    def scene(body: SceneRequest, request: Request) -> dict:
        """What the simulated camera shows: `charuco holder`, `white holder`, `dark`, `sample`…
        (docs/simulator.md); this is how a test or a demo places a calibration target."""
        return request.app.state.daemon.sim_scene(body.scene)

    @r.post("/fault", response_model=Accepted, dependencies=write,
            responses={409: {"description": "the device is not a simulator"}})
    def fault(body: SimFaultRequest, request: Request) -> dict:
        """A fault of the simulated rig, at any time (a session meets it as it would meet a
        real one): `stall Y 0.02` loses 2 % of S2's steps, `reset` restarts the board..."""
        return request.app.state.daemon.sim_fault(body.fault)

    return r
