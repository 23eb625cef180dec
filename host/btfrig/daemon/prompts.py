"""Operator prompts: "put the white card on the holder", answered from the page or REST.

A procedure that needs the technician (a calibration asking for its target) calls
`ask(message)`, which publishes a ``prompt`` event and blocks until someone confirms it
(``POST /api/prompts/{id}/confirm``), or until `cancel_all()` (the procedure was
aborted). The CLI answers the same question at its own prompt.
"""

from __future__ import annotations

import threading
import uuid

from .errors import NotFound
from .event_hub import EventHub


class PromptBoard:
    def __init__(self, hub: EventHub) -> None:
        self._hub = hub
        self._lock = threading.Lock()
        self._open: dict[str, tuple[str, threading.Event, dict]] = {}

    def ask(self, message: str, *, timeout_s: float | None = None, context: dict | None = None) -> bool:
        """Publishes the prompt and waits; True when confirmed, False on timeout or cancel.
        `context` goes into the event (e.g. which calibration asks)."""
        prompt_id = uuid.uuid4().hex[:12]
        done = threading.Event()
        outcome = {"confirmed": False}
        with self._lock:
            self._open[prompt_id] = (message, done, outcome)
        self._hub.publish({"type": "prompt", "prompt": prompt_id, "message": message, **(context or {})})
        try:
            done.wait(timeout_s)
            return outcome["confirmed"]
        finally:
            with self._lock:
                self._open.pop(prompt_id, None)

    def current(self) -> dict | None:
        with self._lock:
            for prompt_id, (message, _, _) in self._open.items():
                return {"id": prompt_id, "message": message}
        return None

    def confirm(self, prompt_id: str) -> None:
        with self._lock:
            entry = self._open.get(prompt_id)
            if entry is None:
                raise NotFound(f"no open prompt {prompt_id!r}")
            entry[2]["confirmed"] = True
        entry[1].set()
        self._hub.publish({"type": "prompt_confirmed", "prompt": prompt_id})

    def cancel_all(self) -> None:
        """Every waiting `ask` returns False (the procedure that asked was aborted)."""
        with self._lock:
            entries = list(self._open.items())
        for prompt_id, (_, done, _) in entries:
            done.set()
            self._hub.publish({"type": "prompt_cancelled", "prompt": prompt_id})
