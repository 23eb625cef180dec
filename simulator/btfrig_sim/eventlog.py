"""The simulators' event log: what the rig did so far, and a way to wait for an event.

Both simulators report in one schema (`{"t", "ev", "steps", ...}`, docs/simulator.md):
the simavr harness prints JSON lines, the twin emits dicts. `EventLog` collects either
from a background thread and lets a test wait for the event it expects.
"""

from __future__ import annotations

import threading
import time
from typing import Callable

from btfrig.errors import BtfrigError


class SimulatorError(BtfrigError):
    """The simulator could not start or stopped unexpectedly."""


class EventLog:
    """The events seen so far, with a way to wait for one.

    Events reach the log from the simulator's own thread, so an event the rig emitted
    before its reply may not be here yet when the reply arrives: call the rig's `sync()`
    first (it returns once every event emitted before the call is in the log).
    """

    def __init__(self) -> None:
        self.events: list[dict] = []
        self._cond = threading.Condition()

    def append(self, ev: dict) -> None:
        with self._cond:
            self.events.append(ev)
            self._cond.notify_all()

    def of(self, kind: str, start: int = 0) -> list[dict]:
        """The events of one kind, from index `start` (a `mark()`) on."""
        with self._cond:
            return [e for e in self.events[start:] if e["ev"] == kind]

    def mark(self) -> int:
        """The index the next event will have: pass it as `start` to see only later ones."""
        with self._cond:
            return len(self.events)

    def wait_for(self, pred: Callable[[dict], bool], timeout_s: float = 10.0, start: int = 0) -> dict:
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for e in self.events[start:]:
                    if pred(e):
                        return e
                left = deadline - time.monotonic()
                if left <= 0:
                    raise SimulatorError(f"no matching simulator event within {timeout_s:g} s; "
                                         f"last: {self.events[-3:]}")
                self._cond.wait(left)
