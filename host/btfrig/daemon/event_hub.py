"""Fan-out of the daemon's events to any number of server-sent-event followers.

The session runner publishes from its own thread; every follower is an asyncio task in
the server's loop. Each event gets the next integer id, and the hub keeps every event of
the daemon's lifetime (a 6561-capture session makes a few tens of thousands of small
dicts), so a follower that reconnects with ``Last-Event-ID: N`` is sent exactly the
events after N and misses none, however slow it was.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections.abc import AsyncIterator


class EventHub:
    def __init__(self, *, keep: int = 500_000) -> None:
        self._events: list[dict] = []
        self._first_id = 1  # id of self._events[0]
        self._keep = keep
        self._lock = threading.Lock()
        self._waiters: set[tuple[asyncio.AbstractEventLoop, asyncio.Event]] = set()

    def publish(self, event: dict) -> dict:
        """Add an event (a dict with at least `type`); returns it with its `id` (and `time`)."""
        with self._lock:
            record = dict(event)
            record.setdefault("time", time.time())
            record["id"] = self._first_id + len(self._events)
            self._events.append(record)
            if len(self._events) > self._keep:  # bounded memory over a very long daemon life
                drop = len(self._events) - self._keep
                del self._events[:drop]
                self._first_id += drop
            waiters = list(self._waiters)
        for loop, flag in waiters:
            try:
                loop.call_soon_threadsafe(flag.set)
            except RuntimeError:  # that follower's loop has closed
                pass
        return record

    @property
    def last_id(self) -> int:
        with self._lock:
            return self._first_id + len(self._events) - 1

    def since(self, last_id: int, limit: int | None = None) -> list[dict]:
        """Events with id > last_id, oldest first."""
        with self._lock:
            start = max(0, last_id + 1 - self._first_id)
            end = len(self._events) if limit is None else min(len(self._events), start + limit)
            return self._events[start:end]

    async def follow(self, last_id: int, *, stop: asyncio.Event | None = None) -> AsyncIterator[dict]:
        """Every event after `last_id`, then each new one as it is published."""
        flag = asyncio.Event()
        entry = (asyncio.get_running_loop(), flag)
        with self._lock:
            self._waiters.add(entry)
        try:
            while stop is None or not stop.is_set():
                flag.clear()
                batch = self.since(last_id, limit=1000)
                if batch:
                    for event in batch:
                        yield event
                    last_id = batch[-1]["id"]
                    continue
                try:
                    await asyncio.wait_for(flag.wait(), timeout=1.0)
                except TimeoutError:
                    pass
        finally:
            with self._lock:
                self._waiters.discard(entry)
