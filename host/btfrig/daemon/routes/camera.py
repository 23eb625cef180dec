"""The camera at the bench: the camera check (docs/camera.md)."""

from __future__ import annotations

from fastapi import APIRouter, Request

from ..camera import camera_status
from ..models import CameraStatus


def router(read) -> APIRouter:
    r = APIRouter(tags=["camera"], dependencies=read)

    @r.get("", response_model=CameraStatus)
    def status(request: Request) -> dict:
        return camera_status(request.app.state.daemon)

    return r
