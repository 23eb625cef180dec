"""The event stream: server-sent events, resumable with Last-Event-ID."""

from __future__ import annotations

import json

from fastapi import APIRouter, Header, Query, Request
from sse_starlette.sse import EventSourceResponse


def router(read) -> APIRouter:
    r = APIRouter(tags=["events"], dependencies=read)

    @r.get("", response_class=EventSourceResponse,
           responses={200: {"content": {"text/event-stream": {}},
                            "description": "one `data:` JSON event per message, with its `id:`"}})
    async def follow(request: Request, last_event_id: int | None = Header(None, ge=0, le=2**53),
                     since: int | None = Query(None, ge=0, le=2**53,
                                               description="like Last-Event-ID, for clients that cannot set headers")):
        hub = request.app.state.daemon.hub
        start = last_event_id if last_event_id is not None else (since if since is not None else 0)

        async def stream():
            async for event in hub.follow(start):
                if await request.is_disconnected():
                    break
                yield {"id": str(event["id"]), "data": json.dumps(event, default=str)}

        return EventSourceResponse(stream(), ping=15)

    return r
