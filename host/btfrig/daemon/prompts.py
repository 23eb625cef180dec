"""Operator prompts: "put the white card on the holder", answered from the page or REST.

A procedure that needs the technician (a calibration asking for its target) calls
`ask(message)`, which publishes a ``prompt`` event and blocks until someone confirms it
(``POST /api/prompts/{id}/confirm``). The CLI answers the same
question at its own prompt.
"""

from __future__ import annotations

import threading
import uuid

from .event_hub import EventHub


class PromptBoard:
    def __init__(self, hub: EventHub) -> None:
        self._hub = hub
        self._lock = threading.Lock()
        self._open: dict[str, tuple[str, threading.Event]] = {}

    def ask(self, message: str, *, timeout_s: float | None = None) -> bool:
        """Publishes the prompt and waits; True when confirmed, False on timeout."""
        prompt_id = uuid.uuid4().hex[:12]
        done = threading.Event()
        with self._lock:
            self._open[prompt_id] = (message, done)
        self._hub.publish({"type": "prompt", "prompt": prompt_id, "message": message})
        try:
            return done.wait(timeout_s)
        finally:
            with self._lock:
                self._open.pop(prompt_id, None)

    def current(self) -> dict | None:
        with self._lock:
            for prompt_id, (message, _) in self._open.items():
                return {"id": prompt_id, "message": message}
        return None

    def confirm(self, prompt_id: str) -> None:
        from .service import NotFound

        with self._lock:
            entry = self._open.get(prompt_id)
        if entry is None:
            raise NotFound(f"no open prompt {prompt_id!r}")
        entry[1].set()
        self._hub.publish({"type": "prompt_confirmed", "prompt": prompt_id})
