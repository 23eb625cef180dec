"""The daemon's one board owner: who holds the rig now, and what the board has done that
no holder has settled.

Frames belong to the board, not to a session. The camera's folder (`frames_dir`) is
shared by every session, calibration and bench shot the daemon runs, and a frame may
still be on its way (the camera's buffer, its card) when the one who fired its shutter
has let go of the board. So the board keeps a ledger of *debts*: shutters fired whose
files have not arrived, each with its owner and where its frames go. Before the next
session or calibration uses the folder, `Lease.settle` waits for every owed frame and
sets it aside (never into the new holder's dataset); a debt that the camera never pays
within a quiet time is written off with a `camera_quiet` event, as a session's own
engine does (docs/sessions.md, "Which frame is whose").

Leases: one holder at a time (a session, a calibration, or a bench call such as a move
or a shutter); a second lease is refused with `Conflict` (a 409) that names the holder,
except that a session or calibration waits for a bench call under way (they are short,
and the page reads the rig every second), and bench calls wait for one another.
The board also keeps the daemon's own link for the bench calls, opened on first use and
closed before the board is lent to a session or a calibration (they connect themselves).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from btfrig.errors import BtfrigError
from btfrig.session import Dataset, WatchedFolder

from .errors import Conflict
from .event_hub import EventHub

# A dataset's frames set aside as `leftover-NAME` in its own rejected/ pay off its
# journal's camera ledger when it resumes (btfrig.session.dataset.OWED_REASONS).
DATASET_REASON = "leftover"


@dataclass
class Debt:
    """Frames the board owes to `owner`: `frames` certain, plus one if `maybe_fired`
    (a shutter call that ended without an answer may have fired)."""

    owner: str  # "session A", "bench", "calibration lab": who fired the shutters
    frames: int
    into: Path  # the folder its frames are set aside in
    reason: str  # the file-name prefix of a frame set aside (what it was)
    maybe_fired: bool = False

    def describe(self) -> dict:
        return {"owner": self.owner, "frames": self.frames, "maybe_fired": self.maybe_fired, "into": str(self.into)}


@dataclass(frozen=True)
class Lease:
    """The board lent to one holder. `connect` opens a link (a holder may reconnect after
    a lost board); `frames_dir` is where the camera's files arrive."""

    kind: str  # "session", "calibration", "bench"
    holder: str  # its id (a session's name, a calibration's name, the bench call)
    board: "Board" = field(repr=False, compare=False)
    since: float = field(default_factory=time.time)

    @property
    def connect(self) -> Callable:
        return self.board.connect

    @property
    def frames_dir(self) -> Path:
        return self.board.frames_dir

    def settle(self, *, cancelled: Callable[[], bool] = lambda: False) -> dict:
        return self.board.settle(cancelled=cancelled)

    def give_back(self, debt: Debt | None = None) -> None:
        self.board.give_back(self, debt)

    def describe(self) -> dict:
        return {"kind": self.kind, "id": self.holder, "since": self.since}


class SettleCancelled(BtfrigError):
    """The holder was aborted while the board waited for frames owed from before."""


class Board:
    """See the module docstring. `quiet_s`: how long the camera must stay quiet before a
    debt is written off (the sessions' frame timeout)."""

    def __init__(self, *, connect: Callable, frames_dir: Path, rejected_dir: Path, hub: EventHub,
                 quiet_s: float) -> None:
        self.connect = connect
        self.frames_dir = Path(frames_dir)
        self.rejected_dir = Path(rejected_dir)
        self.hub = hub
        self.quiet_s = quiet_s
        self._lock = threading.Lock()  # guards the lease and the debts; never held while the rig works
        self._bench_lock = threading.Lock()  # bench calls one after another
        self._lease: Lease | None = None
        self._debts: list[Debt] = []
        self._link = None

    # ------------------------------------------------------------------ leases
    def holder(self) -> Lease | None:
        return self._lease

    def lend(self, kind: str, holder: str) -> Lease:
        """The board for a session or a calibration, or `Conflict` naming whoever holds it.
        A bench call under way (a status read, a move) is short: the lease waits for it."""
        with self._bench_lock, self._lock:
            self._refuse_if_held()
            self._close_link()  # the holder connects itself; the bench link would stand in its way
            self._lease = Lease(kind, holder, self)
        self.hub.publish({"type": "board_lent", "kind": kind, "holder": holder})
        return self._lease

    def _refuse_if_held(self) -> None:
        held = self._lease
        if held is None:
            return
        then = {"session": "pause or abort it first", "calibration": "finish or abort it first"}
        raise Conflict(f"{held.kind} {held.holder} is using the rig: {then.get(held.kind, 'try again soon')}")

    def give_back(self, lease: Lease, debt: Debt | None = None) -> None:
        """Ends `lease`; `debt` is what its holder fired that has not come (it stays on the board)."""
        with self._lock:
            if self._lease is not lease:
                raise RuntimeError(f"{lease.kind} {lease.holder} gives back a board it does not hold")
            if debt is not None and (debt.frames > 0 or debt.maybe_fired):
                self._debts.append(debt)
            self._lease = None
        if lease.kind != "bench":
            self.hub.publish({"type": "board_returned", "kind": lease.kind, "holder": lease.holder,
                              "owed": self.owed()})

    def owed(self) -> dict:
        """The ledger: frames owed in all, whether one more may come, and by whom."""
        with self._lock:
            debts = [d.describe() for d in self._debts]
        return {"frames": sum(d["frames"] for d in debts), "maybe_fired": any(d["maybe_fired"] for d in debts),
                "debts": debts}

    # ------------------------------------------------------------------ the bench
    def bench(self, what: str, fn: Callable, *, frames_into: Path | None = None):
        """Runs fn(link) on the daemon's own link as a short lease named `what`.

        With `frames_into`, fn fires shutters and returns how many it fired: each is a
        frame the board owes, set aside into that folder when it comes. A call that
        failed may have fired one more (it is waited for, then written off)."""
        with self._bench_lock:
            with self._lock:
                self._refuse_if_held()
                lease = self._lease = Lease("bench", what, self)
            fired, failed = 0, False
            try:
                if self._link is None:
                    self._link = self.connect()
                result = fn(self._link)
                fired = int(result) if frames_into is not None else 0
                return result
            except BaseException:
                failed = True
                self._close_link()  # a link that failed is opened again next time, from a clean state
                raise
            finally:
                debt = None
                if frames_into is not None:
                    debt = Debt("bench", fired, frames_into, "bench", maybe_fired=failed)
                self.give_back(lease, debt)

    def _close_link(self) -> None:
        link, self._link = self._link, None
        if link is not None:
            link.close()

    def close(self) -> None:
        with self._bench_lock:
            self._close_link()

    # ------------------------------------------------------------------ settling the frame folder
    def settle(self, *, cancelled: Callable[[], bool] = lambda: False) -> dict:
        """Waits for every owed frame and sets it aside, then sets aside whatever else
        lies in the frame folder (it belongs to no shot of the next holder).

        Frames arrive in the order they were shot, so the owed frames go to the debts
        oldest first. The wait ends when every certain frame has come and, if one more
        may have fired, the camera has been quiet for `quiet_s`; or when the camera has
        been quiet for `quiet_s` with frames still owed: those never come (the camera
        ignored the trigger), and a `camera_quiet` event says so. Raises
        `SettleCancelled` when `cancelled()` turns true (the debts stay)."""
        folder = WatchedFolder(self.frames_dir)
        folder.start(newer_than=0.0)  # every file there now counts, not only new ones
        set_aside: list[dict] = []
        last_arrival = time.monotonic()
        t0 = last_arrival
        while True:
            with self._lock:
                certain = sum(d.frames for d in self._debts)
                maybe = any(d.maybe_fired for d in self._debts)
            quiet = time.monotonic() - last_arrival >= self.quiet_s
            if certain == 0 and (not maybe or quiet):
                break
            if quiet:
                with self._lock:
                    forgiven, self._debts = [d.describe() for d in self._debts], []
                self.hub.publish({"type": "camera_quiet", "owed": certain, "maybe_fired": maybe,
                                  "quiet_s": self.quiet_s, "debts": forgiven})
                break
            if cancelled():
                raise SettleCancelled(f"aborted while waiting for {certain} frame(s) owed from before")
            for path in folder.poll():
                set_aside.append(self._pay(path))
                last_arrival = time.monotonic()
            time.sleep(0.05)
        with self._lock:
            self._debts = [d for d in self._debts if d.frames > 0]  # a maybe-fired shutter: written off when quiet
        for path in folder.existing():
            set_aside.append(self._set_aside(path, self.rejected_dir, "unowned", "nobody"))
        return {"set_aside": set_aside, "waited_s": round(time.monotonic() - t0, 3)}

    def _pay(self, path: Path) -> dict:
        with self._lock:
            debt = next((d for d in self._debts if d.frames > 0), None) or \
                   next((d for d in self._debts if d.maybe_fired), None)
            if debt is not None:
                if debt.frames > 0:
                    debt.frames -= 1
                else:
                    debt.maybe_fired = False
                self._debts = [d for d in self._debts if d.frames > 0 or d.maybe_fired]
        if debt is None:
            return self._set_aside(path, self.rejected_dir, "unowned", "nobody")
        return self._set_aside(path, debt.into, debt.reason, debt.owner)

    def _set_aside(self, path: Path, into: Path, reason: str, owner: str) -> dict:
        # `into` is a rejected/ folder: a dataset's, or the daemon's own DATA/rejected/;
        # the dataset's own reject() names the file and moves it durably (across disks too).
        dest = Dataset(into.parent).reject(path, reason)
        event = {"type": "frame_set_aside", "file": str(dest), "camera_file": path.name, "owner": owner,
                 "reason": reason}
        self.hub.publish(event)
        return event
