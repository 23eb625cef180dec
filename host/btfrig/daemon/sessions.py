"""The daemon's capture sessions: create, start, pause, resume, abort, and their state.

A session is a dataset in --data. Starting one borrows the board (btfrig.daemon.board);
before its engine runs, the board settles the frames owed from before (a session
aborted with frames in flight, a bench shot), so the new session never takes another
shot's frame. When the engine ends, what the camera still owes for its shutters (the
journal's camera ledger) goes back to the board with the dataset's rejected/ folder as
the place for those frames.

Every command goes through one table (btfrig.daemon.session_commands). The state the
API reports comes from one replay of the journal: the running engine's own
(`RunEngine.stored_shots`), or `Dataset.state()` for a session that is not running here.
"""

from __future__ import annotations

import json
import threading
from datetime import datetime, timezone
from pathlib import Path

from btfrig.atomic_file import write_atomic
from btfrig.session import Dataset, SessionState
from btfrig.session.engine import RunEngine, SessionOptions

from .board import DATASET_REASON, Board, Debt, Lease, SettleCancelled
from .camera import CameraRefused, session_frames
from .errors import BadField, Conflict, NotFound
from .event_hub import EventHub
from .names import name_problem
from .plans import PlanStore, plan_captures
from .prompts import PromptBoard
from .session_commands import action_for

ENGINE_RUNNING = ("ready", "running", "pausing", "paused")


class SessionRun:
    """One engine this daemon runs, with the lease it holds the board by."""

    def __init__(self, session_id: str, engine: RunEngine, lease: Lease) -> None:
        self.id, self.engine, self.lease = session_id, engine, lease
        self.settling = True
        self.cancelled = threading.Event()
        self.thread: threading.Thread | None = None
        self.unsubscribe = None

    def alive(self) -> bool:
        return self.thread is not None and self.thread.is_alive()


class Sessions:
    def __init__(self, *, data_dir: Path, rig_path: Path, plans: PlanStore, board: Board, hub: EventHub,
                 prompts: PromptBoard, options: SessionOptions, device: dict, rig_seen: dict) -> None:
        self.data_dir, self.rig_path, self.plans, self.board = data_dir, rig_path, plans, board
        self.hub, self.prompts, self.options, self.device = hub, prompts, options, device
        self.rig_seen = rig_seen  # {"counts": ..., "light": ...}: what the session's events said of the rig
        self.settings_dir = data_dir / ".sessions"  # how the daemon was asked to run each session
        self._lock = threading.RLock()
        self._run: SessionRun | None = None
        self._current: int | None = None

    # ------------------------------------------------------------------ listing
    def datasets(self) -> list[Path]:
        """Every session in --data, started or only created, whose name every route can
        carry (names.py): a folder the CLI made under another name is not offered, rather
        than listed and then 404 everywhere."""
        return sorted(p.parent for p in self.data_dir.glob("*/plan.yaml")
                      if (p.parent / "rig.yaml").exists() and name_problem(p.parent.name) is None)

    def running_id(self) -> str | None:
        run = self._run
        return run.id if run is not None and run.alive() else None

    def last_id(self) -> str | None:
        run = self._run
        return run.id if run is not None else None

    def resumable(self) -> list[str]:
        """Unfinished sessions in --data, the most recently written first (the page offers the first)."""
        started = [root for root in self.datasets() if (root / "journal.jsonl").exists()]
        started.sort(key=lambda root: (root / "journal.jsonl").stat().st_mtime_ns, reverse=True)
        return [root.name for root in started
                if self.state_of(root.name) not in ("complete", *ENGINE_RUNNING, "settling")]

    # ------------------------------------------------------------------ create
    def create(self, plan_id: str, name: str | None, *, process: bool = False, calibration: str | None = None) -> str:
        with self._lock:
            try:
                plan_path = self.plans.path(plan_id)
                self.plans.load(plan_id)
            except KeyError:
                raise NotFound(f"no plan {plan_id!r}") from None
            calibration_dir = self._calibration_dir(calibration) if calibration else None
            name = name or datetime.now(timezone.utc).strftime("%Y%m%d-%H%M%S") + "-" + plan_id.split("-")[0]
            root = self.data_dir / name
            if root.exists():
                raise Conflict(f"dataset {name!r} exists already in {self.data_dir}: choose another name")
            Dataset.create(root, plan_file=plan_path, rig_file=self.rig_path)
            settings = {"process": bool(process or calibration),
                        "calibration": str(calibration_dir) if calibration_dir else None}
            write_atomic(self.settings_dir / f"{name}.json", json.dumps(settings).encode(), parents=True)
            self.hub.publish({"type": "session_created", "session": name, "plan": plan_id, **settings})
            return name

    def _calibration_dir(self, name: str) -> Path:
        folder = self.data_dir / "calibrations" / name
        if not (folder / "calibration.yaml").is_file():
            made = sorted(p.parent.name for p in (self.data_dir / "calibrations").glob("*/calibration.yaml"))
            raise BadField("calibration", f"no calibration {name!r} in {self.data_dir / 'calibrations'} "
                                          f"(made: {', '.join(made) or 'none'})")
        return folder.resolve()

    def settings(self, session_id: str) -> dict:
        """How to run it: as asked at create, else as its journal's last start ran it
        (a dataset the CLI began), else without processing."""
        path = self.settings_dir / f"{session_id}.json"
        if path.exists():
            return json.loads(path.read_text())
        dataset = self._dataset(session_id)
        options = dataset.state().options if dataset.journal_path.exists() else {}
        return {"process": bool(options.get("process")), "calibration": options.get("calibration")}

    # ------------------------------------------------------------------ state
    def _dataset(self, session_id: str) -> Dataset:
        root = self.data_dir / session_id
        if not (root / "journal.jsonl").exists() and not (root / "plan.yaml").exists():
            raise NotFound(f"no session {session_id!r}")
        return Dataset(root)

    def state_of(self, session_id: str) -> str:
        """The state the API reports (btfrig.daemon.session_commands lists them)."""
        run = self._run
        if run is not None and run.id == session_id and run.alive():
            return "settling" if run.settling else run.engine.state
        dataset = self._dataset(session_id)
        if not dataset.journal_path.exists():
            return "created"
        marks = [r for r in dataset.records() if r.get("type") in ("start", "stop")]
        if not marks:
            return "created"
        return (marks[-1].get("exit_status") or "failed") if marks[-1]["type"] == "stop" else "interrupted"

    # ------------------------------------------------------------------ commands
    def command(self, session_id: str, command: str) -> None:
        with self._lock:
            action = action_for(session_id, self.state_of(session_id), command)
            getattr(self, f"_{action}")(session_id)

    def _start(self, session_id: str) -> None:
        dataset = self._dataset(session_id)
        if dataset.journal_path.exists():
            dataset = Dataset.open(dataset.root)
        lease = self.board.lend("session", session_id)  # Conflict while anyone else holds the board
        try:
            options = SessionOptions(**self.options.as_dict())
            settings = self.settings(session_id)
            options.process, options.calibration = settings["process"], settings["calibration"]
            try:  # with a camera: checked before the first move (btfrig.daemon.camera)
                frames = session_frames(self.device, dataset, lease.frames_dir, options)
            except CameraRefused as exc:
                raise Conflict(str(exc)) from None
            engine = RunEngine(dataset, connect=lease.connect, frames=frames, device=self.device, options=options)
        except BaseException:
            lease.give_back()
            raise
        run = SessionRun(session_id, engine, lease)
        run.unsubscribe = engine.subscribe(self._on_event)
        self._run, self._current = run, None
        run.thread = threading.Thread(target=self._drive, args=(run,), name="daemon-session", daemon=True)
        run.thread.start()

    def _pause(self, session_id: str) -> None:
        self._run.engine.pause("operator")

    def _resume(self, session_id: str) -> None:
        self._run.engine.resume()

    def _abort(self, session_id: str) -> None:
        self._run.cancelled.set()  # while it settles, the engine has not started yet
        self._run.engine.abort()

    def _drive(self, run: SessionRun) -> None:
        """Settles the board, runs the engine, gives the board back with the camera's debt;
        then one `session_ended` event, once the dataset is settled."""
        engine, ran = run.engine, False
        try:
            owed = self.board.owed()
            if owed["frames"] or owed["maybe_fired"]:
                self.hub.publish({"type": "session_settling", "session": run.id, "owed": owed})
            run.lease.settle(cancelled=run.cancelled.is_set)
            run.settling = False
            ran = True
            engine.start()
            engine.wait()
        except SettleCancelled as exc:
            self.hub.publish({"type": "session_settle_cancelled", "session": run.id, "message": str(exc)})
        except Exception as exc:  # a frame folder that cannot be read: the session does not start
            self.hub.publish({"type": "session_error", "session": run.id, "message": " ".join(str(exc).split())})
        finally:
            debt = None
            if ran:
                ledger = engine.dataset.state()
                debt = Debt(f"session {run.id}", ledger.frames_owed, engine.dataset.rejected, DATASET_REASON,
                            maybe_fired=ledger.maybe_fired)
            run.lease.give_back(debt)
            run.unsubscribe()
            self.hub.publish({"type": "session_ended", "session": run.id,
                              "state": engine.state if ran else self.state_of(run.id),
                              "timing": dict(engine.timing), "captures": len(engine.plan.captures)})

    def _on_event(self, event: dict) -> None:
        capture, kind = event.get("capture"), event.get("type")
        if kind in ("move", "at_pose", "shutter") and capture is not None:
            self._current = int(capture)
        if event.get("counts"):
            self.rig_seen["counts"] = dict(event["counts"])
        if kind == "light":
            self.rig_seen["light"] = bool(event.get("on"))
        run = self._run
        self.hub.publish({**event, "session": run.id if run else None})

    def close(self, timeout_s: float = 120) -> None:
        """Pauses a running session cleanly (the journal says so)."""
        run = self._run
        if run is not None and run.alive():
            run.cancelled.set()
            run.engine.suspend()
            run.thread.join(timeout_s)

    # ------------------------------------------------------------------ what the API shows
    def session_state(self, session_id: str, *, with_captures: bool = True) -> dict:
        dataset = self._dataset(session_id)
        _, plan = dataset.load()
        state = self.state_of(session_id)
        run = self._run
        engine = run.engine if run is not None and run.id == session_id and not run.settling else None
        elapsed = eta = fault = None
        if engine is not None:  # the engine's own replay of the journal it writes
            stored = engine.stored_shots()
            status = engine.status()
            fault = status.get("fault")
            if state in ENGINE_RUNNING:
                elapsed, eta = status.get("elapsed_s"), status.get("eta_s")
            else:  # ended: the run's length, no longer growing
                elapsed = round(engine.timing.get("run_s", 0.0), 3)
        else:
            replay = dataset.state() if dataset.journal_path.exists() else SessionState()
            stored = replay.stored
            if state != "complete" and replay.last_fault:
                fault = replay.last_fault
            stops = [r for r in dataset.records() if r.get("type") == "stop"] if dataset.journal_path.exists() else []
            if stops and state == stops[-1].get("exit_status"):
                elapsed = (stops[-1].get("timing") or {}).get("run_s")
        done = {int(k.split(":")[1]) for k in stored if k.startswith("capture:")}
        last = next((r for k, r in reversed(stored.items()) if k.startswith("capture:")), None)
        out = {
            "id": session_id, "state": state, "scheme": plan.scheme, "done": len(done), "total": len(plan.captures),
            "elapsed_s": elapsed, "eta_s": eta,
            "fault": None if not fault else {"kind": fault.get("code") or "fault", "message": fault.get("message") or "",
                                             "action": fault.get("todo") or ""},
            "prompt": self.prompts.current(),
            "last_frame": last.get("file") if last else None, "last_frame_capture": last.get("capture") if last else None,
            "process": engine.options.process if engine is not None else self.settings(session_id)["process"],
        }
        if with_captures:
            current = self._current if state in ENGINE_RUNNING and engine is not None else None
            out["captures"] = [{"index": c["index"], "light": c["light"], "view": c["view"],
                                "status": "done" if c["index"] in done else
                                ("current" if c["index"] == current else "pending")} for c in plan_captures(plan)]
        return out
