"""Session events: plain dicts, kept in the journal and offered to subscribers.

Every state change of a session is one event: ``{"type": ..., "time": ..., "capture":
..., "seq": ..., **details}``. ``time`` is the host's wall clock (Unix seconds),
``capture`` the plan's capture index or None (darks, connection, faults between
captures), ``seq`` the event's position in the journal (0, 1, 2 ... across every run of
the session, so a subscriber that reconnects can ask for what it missed).

As in Bluesky's document model, a run is framed by a ``start`` event and a ``stop``
event (with ``exit_status``: complete, paused, aborted or failed); between them, one
event per thing that happened.

Event types (details in docs/sessions.md): start, stop, connected, settings_checked,
homed, light, move, at_pose, shutter, frame_stored, frame_rejected, frame_missing,
frame_corrupt, step_check, invalidated, fault, paused, resumed, aborting, state.
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Callable, Union

Subscriber = Union[Callable[[dict], None], "queue.Queue[dict]"]


def make_event(kind: str, capture: int | None = None, **details: object) -> dict:
    """A new event dict (its ``seq`` is set when it is published)."""
    return {"type": kind, "time": time.time(), "capture": capture, **details}


class EventBus:
    """Delivers each event to every subscriber, in order, from the publishing thread.

    A subscriber is a callable (called with the event; it must be quick: one that raises is
    removed and kept in `failed`, so it cannot stop the rig mid-move) or a
    `queue.Queue` (the event is put without blocking; a full queue drops that
    subscriber's event and counts it in `dropped`).
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._subscribers: list[Subscriber] = []
        self.dropped = 0
        self.failed: list[tuple[Subscriber, BaseException]] = []

    def subscribe(self, subscriber: Subscriber) -> Callable[[], None]:
        """Adds a subscriber; returns a function that removes it."""
        if not (callable(subscriber) or isinstance(subscriber, queue.Queue)):
            raise TypeError(f"a subscriber is a callable or a queue.Queue, got {type(subscriber).__name__}")
        with self._lock:
            self._subscribers.append(subscriber)

        def unsubscribe() -> None:
            with self._lock:
                if subscriber in self._subscribers:
                    self._subscribers.remove(subscriber)

        return unsubscribe

    def publish(self, event: dict) -> None:
        with self._lock:
            targets = list(self._subscribers)
        for sub in targets:
            if isinstance(sub, queue.Queue):
                try:
                    sub.put_nowait(event)
                except queue.Full:
                    self.dropped += 1
                continue
            try:
                sub(event)
            except Exception as exc:  # a broken subscriber must not stop the rig mid-move
                self.failed.append((sub, exc))
                with self._lock:
                    if sub in self._subscribers:
                        self._subscribers.remove(sub)
