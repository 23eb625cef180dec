"""Calibrations run by the daemon: the same sessions as `btfrig calibrate --device`, with
the technician's prompts on the page and over REST (`prompt` events, a confirm call).

One calibration at a time, and never while a capture session runs: it borrows the board
from the daemon's board owner (btfrig.daemon.board), which first settles the frames owed
from before, and gives it back when it ends. It writes into DATA/calibrations/NAME/, the directory `btfrig process
--calibration` takes; several kinds made under one name build one calibration (flat
before colour).
"""

from __future__ import annotations

import threading
from datetime import datetime, timezone
from pathlib import Path

from btfrig.calibrating import Aborted, CalibrationRunner, plan_for
from btfrig.calibrating.parts import check_ready
from btfrig.calibrating.plan import PlanError
from btfrig.errors import BtfrigError
from btfrig.session import WatchedFolder

from .board import Board, Debt, SettleCancelled
from .errors import BadField, Conflict, NotFound
from .event_hub import EventHub
from .prompts import PromptBoard

ACTIVE = ("running",)


class BoardPrompter:
    """A `btfrig.calibrating.Prompter` over the daemon's prompt board."""

    def __init__(self, board: PromptBoard, hub: EventHub, calibration_id: str, aborted: threading.Event) -> None:
        self.board, self.hub, self.calibration_id, self.aborted = board, hub, calibration_id, aborted

    def ask(self, message: str) -> None:
        if self.aborted.is_set() or not self.board.ask(message, context={"calibration": self.calibration_id}) \
                or self.aborted.is_set():
            raise Aborted(f"calibration {self.calibration_id}: aborted at the prompt")

    def say(self, text: str) -> None:
        self.hub.publish({"type": "calibration_progress", "calibration": self.calibration_id, "message": text})


class Calibrations:
    def __init__(self, *, data_dir: Path, rig, hub: EventHub, prompts: PromptBoard, board: Board) -> None:
        self.root = Path(data_dir) / "calibrations"
        self.rejected = Path(data_dir) / "rejected"
        self.rig, self.hub, self.prompts, self.board = rig, hub, prompts, board
        self._lock = threading.Lock()
        self._state: dict | None = None
        self._aborted = threading.Event()
        self._shooting = False  # a target was confirmed: shutters may have fired
        self._thread: threading.Thread | None = None

    def running(self) -> str | None:
        state = self._state
        return state["id"] if state and state["state"] in ACTIVE else None

    def start(self, kind: str, name: str | None, *, light_deg: float | None = None, shots: int | None = None) -> dict:
        with self._lock:
            if self.running():
                raise Conflict(f"calibration {self._state['id']} is running: one at a time")
            name = name or datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S")
            out = self.root / name
            try:
                plan = plan_for(kind, self.rig, light_deg=light_deg, frames=shots)
            except PlanError as exc:
                raise BadField("light_deg" if light_deg is not None else "shots", str(exc)) from None
            try:
                check_ready(kind, out)
            except BtfrigError as exc:
                raise Conflict(str(exc)) from None
            # Running first, then the board, both under this lock: no moment in which the
            # board is the calibration's and the daemon does not say it runs.
            previous = self._state
            self._aborted = threading.Event()
            self._shooting = False
            self._state = {"id": name, "kind": kind, "state": "running", "out": str(out), "shots": plan.shots,
                           "frames_shot": 0, "prompt": None, "figures": None, "refused": None, "error": None,
                           "file": None}
            try:
                lease = self.board.lend("calibration", name)  # Conflict while a session (or anyone) holds it
            except BaseException:
                self._state = previous
                raise
            prompter = BoardPrompter(self.prompts, self.hub, name, self._aborted)
            runner = CalibrationRunner(plan, self.rig, connect=lease.connect, frames=WatchedFolder(lease.frames_dir),
                                       out=out, prompter=prompter, on_event=self._on_event,
                                       cancelled=self._aborted.is_set)
            self._thread = threading.Thread(target=self._run, args=(runner, lease), name="calibration", daemon=True)
            self._thread.start()
            return self.state()

    def _on_event(self, event: dict) -> None:
        state = self._state
        if state is not None and event["type"] == "calibration_frame":
            state["frames_shot"] += 1
        if event["type"] == "target_confirmed":
            self._shooting = True
        self.hub.publish({**event, "calibration": state["id"] if state else None})

    def _run(self, runner: CalibrationRunner, lease) -> None:
        state = self._state
        assert state is not None
        try:
            lease.settle(cancelled=self._aborted.is_set)  # the frames owed from before are set aside first
            result = runner.run()
            state.update(figures=result.figures, refused=result.refused,
                         file=str(result.file) if result.file else None,
                         state="refused" if result.refused else "done")
        except (Aborted, SettleCancelled) as exc:
            state.update(state="aborted", error=str(exc))
        except Exception as exc:  # a lost board, a missing frame: the calibration failed, the daemon lives on
            state.update(state="failed", error=" ".join(str(exc).split()))
        finally:
            # The runner waits for each shot's frame before the next, so only a calibration
            # that failed while shooting can leave one in flight (a frame timeout, a shutter
            # call cut short): the board waits for it before the next holder, then writes it off.
            lease.give_back(Debt(f"calibration {state['id']}", 0, self.rejected, "calibration",
                                 maybe_fired=state["state"] == "failed" and self._shooting))
            self.hub.publish({"type": "calibration_ended", "calibration": state["id"], "state": state["state"],
                              "figures": state["figures"], "refused": state["refused"], "error": state["error"]})

    def state(self, calibration_id: str | None = None) -> dict | None:
        state = self._state
        if calibration_id is not None and (state is None or state["id"] != calibration_id):
            raise NotFound(f"no calibration {calibration_id!r} in this daemon")
        if state is None:
            return None
        return {**state, "prompt": self.prompts.current() if state["state"] in ACTIVE else None}

    def abort(self, calibration_id: str) -> None:
        self.state(calibration_id)  # 404 for another id
        if not self.running():
            raise Conflict(f"calibration {calibration_id} is not running")
        self._aborted.set()
        self.prompts.cancel_all()

    def wait(self, timeout_s: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout_s)

    def listing(self) -> list[str]:
        return sorted(p.parent.name for p in self.root.glob("*/calibration.yaml"))
