"""A small client for lab scripts that drive the btfrig daemon over REST.

>>> from btfrig.daemon.client import DaemonClient          # doctest: +SKIP
>>> rig = DaemonClient("http://127.0.0.1:8000", token="...")  # doctest: +SKIP
>>> plan = rig.create_plan("btf-a")                        # doctest: +SKIP
>>> session = rig.create_session(plan["id"])               # doctest: +SKIP
>>> rig.start(session["id"])                               # doctest: +SKIP
>>> for event in rig.events(until=("session_ended",)):  # doctest: +SKIP
...     print(event["type"], event.get("capture"))

Every call raises `DaemonError` with the HTTP status and the daemon's message when the
daemon refuses it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Iterator

import httpx
from httpx_sse import connect_sse


class DaemonError(RuntimeError):
    def __init__(self, status: int, detail) -> None:
        super().__init__(f"{status}: {detail}")
        self.status = status
        self.detail = detail


class DaemonClient:
    def __init__(self, base_url: str = "http://127.0.0.1:8000", *, token: str | None = None,
                 timeout_s: float = 30.0) -> None:
        token = token if token is not None else os.environ.get("BTFRIG_TOKEN")
        headers = {"Authorization": f"Bearer {token}"} if token else {}
        self.http = httpx.Client(base_url=base_url, headers=headers, timeout=timeout_s)

    def close(self) -> None:
        self.http.close()

    def __enter__(self) -> "DaemonClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _call(self, method: str, path: str, **kw):
        r = self.http.request(method, path, **kw)
        if r.status_code >= 400:
            try:
                detail = r.json().get("detail")
            except (ValueError, AttributeError):
                detail = r.text
            raise DaemonError(r.status_code, detail)
        return r.json() if r.headers.get("content-type", "").startswith("application/json") else r.content

    # --- meta and rig -------------------------------------------------------------------
    def health(self) -> dict:
        return self._call("GET", "/api/health")

    def rig(self) -> dict:
        return self._call("GET", "/api/rig")

    def home(self) -> dict:
        return self._call("POST", "/api/rig/home")

    def move(self, *, degrees: dict | None = None, steps: dict | None = None) -> dict:
        body = {k: v for k, v in (("degrees", degrees), ("steps", steps)) if v is not None}
        return self._call("POST", "/api/rig/move", json=body)

    def light(self, on: bool) -> dict:
        return self._call("POST", "/api/rig/light", json={"on": on})

    def shutter(self) -> dict:
        return self._call("POST", "/api/rig/shutter")

    # --- plans and sessions -------------------------------------------------------------
    def create_plan(self, scheme: str, *, policy: str = "shift", schemes: dict[str, dict] | None = None) -> dict:
        """A plan for `scheme`; `schemes` sends user schemes by name (each a scheme file's
        body, e.g. ``yaml.safe_load`` of it), which `scheme` then names."""
        body = {"scheme": scheme, "policy": policy} | ({"schemes": schemes} if schemes else {})
        return self._call("POST", "/api/plans", json=body)

    def create_session(self, plan_id: str, *, name: str | None = None, process: bool = False,
                       calibration: str | None = None) -> dict:
        body = {"plan_id": plan_id} | ({"name": name} if name else {}) | ({"process": True} if process else {}) \
            | ({"calibration": calibration} if calibration else {})
        return self._call("POST", "/api/sessions", json=body)

    def session(self, session_id: str) -> dict:
        return self._call("GET", f"/api/sessions/{session_id}")

    def start(self, session_id: str) -> dict:
        return self._call("POST", f"/api/sessions/{session_id}/start")

    def pause(self, session_id: str) -> dict:
        return self._call("POST", f"/api/sessions/{session_id}/pause")

    def resume(self, session_id: str) -> dict:
        return self._call("POST", f"/api/sessions/{session_id}/resume")

    def abort(self, session_id: str) -> dict:
        return self._call("POST", f"/api/sessions/{session_id}/abort")

    # --- calibrations and prompts ---------------------------------------------------------
    def start_calibration(self, kind: str, *, name: str | None = None, light_deg: float | None = None,
                          shots: int | None = None) -> dict:
        body = {"kind": kind} | {k: v for k, v in (("name", name), ("light_deg", light_deg), ("shots", shots))
                                 if v is not None}
        return self._call("POST", "/api/calibrations", json=body)

    def calibration(self, calibration_id: str) -> dict:
        return self._call("GET", f"/api/calibrations/{calibration_id}")

    def abort_calibration(self, calibration_id: str) -> dict:
        return self._call("POST", f"/api/calibrations/{calibration_id}/abort")

    def confirm(self, prompt_id: str) -> dict:
        return self._call("POST", f"/api/prompts/{prompt_id}/confirm")

    def sim_scene(self, scene: str) -> dict:
        """On a simulated rig: what its camera shows (`charuco holder`, `white holder`, `dark`, ...)."""
        return self._call("POST", "/api/sim/scene", json={"scene": scene})

    def sim_fault(self, fault: str) -> dict:
        """On a simulated rig: one of its faults (`stall Y 0.02`, `reset`, ...)."""
        return self._call("POST", "/api/sim/fault", json={"fault": fault})

    # --- datasets -------------------------------------------------------------------------
    def datasets(self) -> list[dict]:
        return self._call("GET", "/api/datasets")

    def manifest(self, dataset: str) -> dict:
        return self._call("GET", f"/api/datasets/{dataset}/manifest")

    def frame(self, dataset: str, capture: int) -> bytes:
        return self._call("GET", f"/api/datasets/{dataset}/frames/{capture}")

    # --- events ---------------------------------------------------------------------------
    def events(self, *, last_event_id: int | None = None, until: Iterable[str] = (),
               timeout_s: float | None = None) -> Iterator[dict]:
        """Follow the event stream; stops after an event whose type is in `until`.

        A dropped connection is picked up again with `Last-Event-ID`, so no event is missed.
        """
        stop_types = set(until)
        last = last_event_id
        while True:
            headers = {"Last-Event-ID": str(last)} if last is not None else {}
            try:
                with connect_sse(self.http, "GET", "/api/events", headers=headers,
                                 timeout=httpx.Timeout(timeout_s or 30.0, read=timeout_s)) as source:
                    for sse in source.iter_sse():
                        if not sse.data:
                            continue
                        event = json.loads(sse.data)
                        last = int(sse.id) if sse.id else last
                        yield event
                        if event.get("type") in stop_types:
                            return
            except httpx.ReadTimeout:
                raise
            except (httpx.RemoteProtocolError, httpx.ReadError):
                continue  # the server dropped us: reconnect from the last id we saw
