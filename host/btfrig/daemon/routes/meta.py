"""Health and version."""

from __future__ import annotations

from fastapi import APIRouter, Request

import btfrig

from ..models import Health, Version


def router(read) -> APIRouter:
    r = APIRouter(tags=["meta"], dependencies=read)

    @r.get("/health", response_model=Health)
    def health(request: Request) -> Health:
        d = request.app.state.daemon
        return Health(status="ok", rig_connected=d.device_open, session=d.running_session_id())

    @r.get("/version", response_model=Version)
    def version() -> Version:
        return Version(software=btfrig.__version__, api="1")

    return r
