"""The one replay of a session's journal: records in, the session's state out.

`replay(records)` folds the journal (btfrig.session.journal) into a `SessionState`: what
is stored and whose, what must be retaken (`invalidated` records: lost steps, frames in
doubt), the faults, the last frame, where the joints are known to stand and the camera
ledger (docs/sessions.md, "Which frame is whose"). `summarize` turns a state and the
session's shots into the counts every reader shows: the engine on resume, `btfrig
session status`, the daemon (live and after a restart) and processing all read a
session through here, so no second count can drift from it.

A pure function of the records: this module imports no engine, link or file code.

Examples
--------
>>> state = replay([
...     {"seq": 0, "type": "start", "darks": 0},
...     {"seq": 1, "type": "shutter", "shot": "capture:0"},
...     {"seq": 2, "type": "frame_stored", "shot": "capture:0", "file": "raw/capture-00000.dng"},
...     {"seq": 3, "type": "invalidated", "shots": ["capture:0"], "reason": "lost steps"},
... ])
>>> summary = summarize(state, ["capture:0", "capture:1"])
>>> summary.captures_done, summary.to_retake, summary.pending
(0, ['capture:0'], ['capture:0', 'capture:1'])
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

# Files set aside that were frames of shots the journal had fired: they pay off the
# camera ledger (`SessionState.frames_owed`). Others ("unexpected", "stale",
# "ambiguous", "suspect") do not: ambiguous ones are paid off by their shots'
# `frame_missing`, suspect ones were stored (and paid off) before they were doubted.
OWED_REASONS = ("leftover", "unjournaled")


@dataclass
class SessionState:
    """What the journal says (see `from_records`)."""

    stored: dict[str, dict] = field(default_factory=dict)  # shot key -> its frame_stored event
    attempts: dict[str, int] = field(default_factory=dict)  # failed shots since the last stored frame
    pose: dict[str, int] | None = None  # last verified counts by joint id (None: unknown)
    moving: dict | None = None  # the move event of a move not yet verified
    board_fault_while_moving: bool = False  # the runner saw the board stop during that move
    turntable_zeroed: bool = False  # S3's zero was set in this session (G28 Z P)
    capture_high_water: float | None = None  # latest camera capture time stored or rejected
    # The camera ledger (docs/sessions.md, "Which frame is whose"): frames the camera may
    # still deliver for shutters that fired, over every run of the session, and whether a
    # shutter may have fired that the journal never heard (`shoot` without `shutter`).
    frames_owed: int = 0
    maybe_fired: bool = False
    complete: bool = False
    last_fault: dict | None = None
    runs: int = 0
    device: dict | None = None
    darks: int = 0
    options: dict = field(default_factory=dict)
    next_seq: int = 0
    retake: dict[str, str] = field(default_factory=dict)  # shot key -> why it was invalidated, until stored again
    faults: list[dict] = field(default_factory=list)  # every fault record, in order
    last_frame: dict | None = None  # the last frame_stored record
    stopped: bool = False  # the last run's `stop` is the journal's last run record

    @classmethod
    def from_records(cls, records: list[dict]) -> "SessionState":
        s = cls()
        for r in records:
            s.apply(r)
        return s

    def apply(self, r: dict) -> None:
        """One more journal record."""
        kind = r.get("type")
        self.next_seq = max(self.next_seq, int(r.get("seq", -1)) + 1)
        if kind == "start":
            self.runs += 1
            self.device = r.get("device") or self.device
            self.darks = int(r.get("darks", self.darks))
            self.options = dict(r.get("options") or self.options)
            self.complete = False
            self.stopped = False
        elif kind in ("homed", "at_pose", "turntable_set"):
            if r.get("counts"):
                self.pose = dict(r["counts"])
            if kind in ("homed", "turntable_set"):
                self.turntable_zeroed = True
            self.moving, self.board_fault_while_moving = None, False
        elif kind == "move":
            self.moving, self.board_fault_while_moving = dict(r), False
        elif kind == "move_sent":
            if self.moving is not None:
                self.moving["sent"] = True
        elif kind == "fault":
            self.last_fault = r
            self.faults.append(r)
            if r.get("code") in ("board_reset", "board_lost") and self.moving is not None:
                self.board_fault_while_moving = True
            if r.get("code") not in ("board_reset", "board_lost"):
                self.maybe_fired = False  # a refusal: the shutter did not fire
        elif kind == "shoot":
            self.maybe_fired = True
        elif kind == "shutter":
            self.maybe_fired = False
            self.frames_owed += max(1, int(r.get("fired", 1)))  # the firmware's count since the last
        elif kind == "frame_stored":
            self.stored[r["shot"]] = r
            self.retake.pop(r["shot"], None)
            self.last_frame = r
            self.attempts.pop(r["shot"], None)
            self._high(r.get("capture_ts"))
            self._delivered()
        elif kind in ("frame_missing", "frame_corrupt"):
            self.attempts[r["shot"]] = self.attempts.get(r["shot"], 0) + 1
            self._high(r.get("capture_ts"))
            self._delivered()  # corrupt: it came; missing: the runner waited until the camera was quiet
        elif kind == "frame_rejected":
            self._high(r.get("capture_ts"))
            if r.get("reason") in OWED_REASONS:
                self._delivered()
        elif kind == "camera_quiet":  # nothing more can come: what is still owed never will
            self.frames_owed, self.maybe_fired = 0, False
        elif kind == "camera_clock":  # the camera's clock went back: follow it
            self.capture_high_water = r.get("capture_ts")
        elif kind == "invalidated":
            for key in r.get("shots", []):
                if self.stored.pop(key, None) is not None:
                    self.retake[key] = str(r.get("reason") or "invalidated")
        elif kind == "stop":
            self.complete = r.get("exit_status") == "complete"
            self.stopped = True

    def _delivered(self) -> None:
        if self.frames_owed > 0:
            self.frames_owed -= 1
        elif self.maybe_fired:
            self.maybe_fired = False  # it had fired: this was its frame

    def _high(self, ts: float | None) -> None:
        if ts is not None and (self.capture_high_water is None or ts > self.capture_high_water):
            self.capture_high_water = ts


def replay(records: Iterable[dict]) -> SessionState:
    """The state a journal's records say, in order (see the module docstring)."""
    return SessionState.from_records(list(records))


@dataclass(frozen=True)
class Summary:
    """The counts of a session, as every reader shows them."""

    status: str  # "complete", "in_progress" or "new"
    captures_total: int
    captures_done: int
    darks_total: int
    darks_done: int
    pending: list[str]  # shots not stored, in plan order (retakes included)
    to_retake: list[str]  # shots stored once, then invalidated, not stored again
    faults: list[dict]
    last_frame: str | None  # the file of the last frame stored (dataset-relative)
    runs: int

    def as_dict(self) -> dict:
        return {"status": self.status, "captures_total": self.captures_total, "captures_done": self.captures_done,
                "darks_total": self.darks_total, "darks_done": self.darks_done, "pending": list(self.pending),
                "to_retake": list(self.to_retake), "faults": len(self.faults), "last_frame": self.last_frame,
                "runs": self.runs}


def summarize(state: SessionState, shots: Iterable[str]) -> Summary:
    """The counts of `state` over the session's `shots` (keys in plan order: the start
    darks, the captures, the end darks; btfrig.session.dataset.plan_shots)."""
    keys = list(shots)
    captures = [k for k in keys if k.startswith("capture:")]
    darks = [k for k in keys if k.startswith("dark:")]
    pending = [k for k in keys if k not in state.stored]
    status = "complete" if state.complete else ("in_progress" if state.runs else "new")
    last = state.last_frame.get("file") if state.last_frame and state.last_frame["shot"] in state.stored else None
    return Summary(status=status, captures_total=len(captures),
                   captures_done=sum(1 for k in captures if k in state.stored),
                   darks_total=len(darks), darks_done=sum(1 for k in darks if k in state.stored),
                   pending=pending, to_retake=[k for k in keys if k in state.retake],
                   faults=list(state.faults), last_frame=last, runs=state.runs)
