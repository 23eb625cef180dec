"""`btfrig session run|resume|status`: capture a plan into a dataset, survive faults.

`run` creates the dataset and runs the plan on the device; `resume` continues a
dataset from the first shot whose frame is not stored (the dataset remembers its
device; --device overrides it); `status` says where a dataset stands and rebuilds its
manifest from the journal. While running: a progress bar; Ctrl-C pauses after the
shot under way, a second Ctrl-C aborts (the dataset stays resumable). See
docs/sessions.md.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
import time
from pathlib import Path

from btfrig.errors import BtfrigError

EXIT_SUSPENDED, EXIT_ABORTED = 3, 4


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("session", help="run a plan on the rig into a dataset; resume; status",
                              description=__doc__)
    sub = p.add_subparsers(dest="session_command", required=True, metavar="SUBCOMMAND")

    def device_args(s: argparse.ArgumentParser, required: bool) -> None:
        s.add_argument("--device", required=required, metavar="PORT|sim",
                       help="the board's serial port, or `sim` to start a simulated rig with its camera")
        s.add_argument("--firmware", metavar="ELF", help="with --device sim: run this firmware ELF in simavr (default: the twin)")
        s.add_argument("--frames", metavar="DIR", help="the folder the camera's files arrive in (with a PORT: this "
                                                       "or --camera)")
        s.add_argument("--camera", metavar="gphoto2[:MODEL[@PORT]]",
                       help="download the frames from the camera through libgphoto2, after the camera check "
                            "(docs/camera.md); with --device sim, the simulated camera's card")
        s.add_argument("--sim-option", action="append", default=[], metavar="ARG",
                       help="with --device sim: one more argument for `btfrig sim serve` (repeatable)")

    def run_args(s: argparse.ArgumentParser) -> None:
        s.add_argument("--frame-timeout", type=float, metavar="S", help="seconds a shot waits for its frame (default 30)")
        s.add_argument("--frame-retries", type=int, metavar="N", help="retakes for a missing or corrupt frame before pausing (default 2)")
        s.add_argument("--step-check-every", type=int, metavar="N",
                       help="check for lost steps at the home switches every N captures (default: at the end only)")
        s.add_argument("--buffer-frames", type=int, metavar="N",
                       help="shots that may wait for their frames at once (default: the rig file's camera.buffer_frames)")
        s.add_argument("--min-free-mb", type=float, metavar="MB", help="pause when the dataset's disk has less free space")
        s.add_argument("--no-progress", action="store_true", help="one line per frame instead of a progress bar")
        s.add_argument("--process", action="store_true",
                       help="process each stored frame into textures.zarr while capturing (btfrig process, niced)")
        s.add_argument("--calibration", metavar="DIR", help="with --process: the calibration directory "
                       "(default: the one the dataset was last processed with)")
        s.add_argument("--process-workers", type=int, metavar="N", help="with --process: the pipeline's processes (default 1)")

    r = sub.add_parser("run", help="run a plan into a new dataset", description="Run a plan into a new dataset folder.")
    r.add_argument("--plan", required=True, metavar="PLAN", help="the plan file (btfrig plan --out)")
    r.add_argument("--rig", metavar="FILE", help="rig file (default: the one the plan was made for)")
    r.add_argument("--out", required=True, metavar="DATASET", help="the dataset folder to create")
    r.add_argument("--darks", type=int, default=2, metavar="N", help="dark frames at the start and at the end (default 2)")
    device_args(r, required=True)
    run_args(r)
    r.set_defaults(func=run_new)

    u = sub.add_parser("resume", help="continue a dataset from its first missing frame",
                       description="Continue a dataset: home again, then shoot every capture not yet stored.")
    u.add_argument("dataset", metavar="DATASET")
    u.add_argument("--turntable-deg", type=float, metavar="DEG",
                   help="where the turntable stands (after the runner said it cannot know)")
    device_args(u, required=False)
    run_args(u)
    u.set_defaults(func=run_resume)

    s = sub.add_parser("status", help="where a dataset stands (and rebuild its manifest)")
    s.add_argument("dataset", metavar="DATASET")
    s.add_argument("--json", action="store_true", help="print one JSON object")
    s.set_defaults(func=run_status)


def _error(exc: Exception) -> int:
    print(f"btfrig session: error: {' '.join(str(exc).split())}", file=sys.stderr)
    return 1


def _options(args: argparse.Namespace, base: dict | None = None):
    from btfrig.session.engine import SessionOptions

    opts = SessionOptions()
    for key, value in (base or {}).items():
        if hasattr(opts, key) and key != "turntable_deg":
            setattr(opts, key, value)
    if args.frame_timeout is not None:
        opts.frame_timeout_s = args.frame_timeout
    if args.frame_retries is not None:
        opts.frame_retries = args.frame_retries
    if args.step_check_every is not None:
        opts.step_check_every = args.step_check_every
    if args.buffer_frames is not None:
        if args.buffer_frames < 1:
            raise BtfrigError(f"--buffer-frames must be at least 1, got {args.buffer_frames}")
        opts.buffer_frames = args.buffer_frames
    if args.min_free_mb is not None:
        opts.min_free_bytes = int(args.min_free_mb * 2**20)
    if getattr(args, "darks", None) is not None:
        opts.darks = args.darks
    if args.process or args.calibration:
        opts.process = True
    if args.calibration:
        path = Path(args.calibration)
        if not (path / "calibration.yaml").is_file():
            raise BtfrigError(f"--calibration {path}: not a calibration directory (no calibration.yaml)")
        opts.calibration = str(path.resolve())
    if args.process_workers is not None:
        if args.process_workers < 1:
            raise BtfrigError(f"--process-workers must be at least 1, got {args.process_workers}")
        opts.process_workers = args.process_workers
    if getattr(args, "turntable_deg", None) is not None:
        opts.turntable_deg = args.turntable_deg
    return opts


def run_new(args: argparse.Namespace) -> int:
    from btfrig.planning.plan_file import load_plan
    from btfrig.session import Dataset
    from btfrig.session.device import device_spec

    try:
        rig_file = args.rig or load_plan(args.plan).rig_path
        spec = device_spec(args.device, firmware=args.firmware, frames=args.frames, camera=args.camera)
        dataset = Dataset.create(args.out, plan_file=args.plan, rig_file=rig_file)
        if args.darks < 0:
            raise BtfrigError(f"--darks must be 0 or more, got {args.darks}")
        return _drive(dataset, spec, _options(args), args)
    except BtfrigError as exc:
        return _error(exc)


def run_resume(args: argparse.Namespace) -> int:
    from btfrig.session import Dataset
    from btfrig.session.device import device_spec

    try:
        dataset = Dataset.open(args.dataset)
        state = dataset.state()
        if state.complete:
            print(f"btfrig session: {dataset.root} is complete; nothing to resume")
            return 0
        if args.device:
            spec = device_spec(args.device, firmware=args.firmware, frames=args.frames, camera=args.camera)
        elif state.device:
            spec = dict(state.device)
            if args.frames:
                spec["frames"] = str(Path(args.frames).resolve())
        else:
            raise BtfrigError(f"{dataset.root}: the journal names no device; give --device")
        return _drive(dataset, spec, _options(args, state.options), args)
    except BtfrigError as exc:
        return _error(exc)


def _drive(dataset, spec: dict, options, args: argparse.Namespace) -> int:
    from btfrig.session.device import open_device, open_frames
    from btfrig.session.engine import RunEngine

    device = open_device(dataset, spec, sim_args=args.sim_option)
    try:
        frames = open_frames(dataset, spec, device)
        if spec.get("camera"):
            _camera_check(dataset, spec, frames)
            if args.frame_retries is None:
                options.frame_retries = 1  # a camera that gave no frame is retaken once, then asked why
        engine = RunEngine(dataset, connect=device.connect, frames=frames, device=spec, options=options)
        return _supervise(engine, no_progress=args.no_progress)
    finally:
        device.close()


def _camera_check(dataset, spec: dict, frames) -> None:
    """The camera check before the first move: printed, refused with what to change, and
    its reading kept in the device record (so the journal and the manifest have it)."""
    from btfrig.camera import check_before_session
    from btfrig.session import plan_shots

    rig, plan = dataset.load()
    shots = plan_shots(plan, darks=dataset.state().darks if dataset.journal_path.exists() else 2)
    check_before_session(frames, rig, frames_needed=len(shots), spec=spec,
                         say=lambda item: print(f"camera check: {item.level}: {item.message}", file=sys.stderr))


def _supervise(engine, *, no_progress: bool) -> int:
    """Runs the engine in its thread; this thread shows progress and handles Ctrl-C."""
    from btfrig.session.faults import SELF_CLEARING

    interrupts = {"n": 0}

    def on_sigint(signum, frame) -> None:
        interrupts["n"] += 1
        try:
            if interrupts["n"] == 1:
                engine.pause("Ctrl-C")
            else:
                engine.abort()
        except BtfrigError as exc:  # refused by the engine's state (already pausing, stopping, ended)
            print(f"btfrig session: {' '.join(str(exc).split())}", file=sys.stderr)

    previous = signal.signal(signal.SIGINT, on_sigint) if threading.current_thread() is threading.main_thread() else None
    progress = _Progress(engine, plain=no_progress or not sys.stderr.isatty())
    engine.subscribe(progress.on_event)
    started = time.monotonic()
    prompted = False
    try:
        engine.start()
        with progress:
            while engine.state not in ("complete", "suspended", "aborted", "failed"):
                time.sleep(0.1)
                if engine.state == "paused" and not prompted:
                    prompted = True
                    fault = engine.status()["fault"] or {}
                    progress.say(f"PAUSED: {fault.get('message', 'paused')}\n  what to do: {fault.get('todo', '')}")
                    if fault.get("code") in SELF_CLEARING:
                        progress.say("  waiting: the session goes on by itself (Ctrl-C pauses for good)")
                    elif sys.stdin.isatty():
                        progress.say("  Enter resumes here; Ctrl-C aborts (`btfrig session resume` continues later)")
                        interrupts["n"] = 1
                        threading.Thread(target=_resume_on_enter, args=(engine,), daemon=True).start()
                    else:
                        progress.say(f"  no operator at this terminal: stopping; continue with "
                                     f"`btfrig session resume {engine.dataset.root}`")
                        try:
                            engine.suspend()
                        except BtfrigError:
                            pass  # it ended meanwhile, or is already stopping: the loop sees it
                elif engine.state == "running" and prompted:
                    prompted = False
                    interrupts["n"] = 0
        engine.wait()
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    status = engine.status()
    elapsed = time.monotonic() - started
    print(f"btfrig session: {status['state']}: {status['captures_stored']} of {status['captures_total']} captures "
          f"and {status['darks_stored']} darks stored in {engine.dataset.root} ({elapsed:.0f} s this run)")
    if status["state"] == "complete":
        return 0
    if status["state"] in ("suspended",):
        return EXIT_SUSPENDED
    if status["state"] == "aborted":
        print(f"  the dataset is kept; `btfrig session resume {engine.dataset.root}` continues it")
        return EXIT_ABORTED
    if status.get("reason"):
        print(f"btfrig session: error: {' '.join(str(status['reason']).split())}", file=sys.stderr)
    return 1


def _resume_on_enter(engine) -> None:
    try:
        sys.stdin.readline()
    except (OSError, ValueError):
        return
    if engine.state == "paused":
        try:
            engine.resume()
        except BtfrigError as exc:  # e.g. the disk is still full: say so, stay paused
            print(f"btfrig session: {' '.join(str(exc).split())}", file=sys.stderr)


class _Progress:
    """A rich progress bar (captures done/left, elapsed, ETA, last frame), or plain lines."""

    def __init__(self, engine, *, plain: bool) -> None:
        self.engine = engine
        self.plain = plain
        self._bar = None
        self._task = None

    def __enter__(self) -> "_Progress":
        status = self.engine.status()
        if not self.plain:
            from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                       TimeRemainingColumn)

            self._bar = Progress(TextColumn("[bold]captures"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("elapsed"), TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
                                 TextColumn("{task.fields[last]}"), transient=False)
            self._bar.__enter__()
            self._task = self._bar.add_task("captures", total=status["captures_total"],
                                            completed=status["captures_stored"], last="")
        return self

    def __exit__(self, *exc: object) -> None:
        if self._bar is not None:
            self._bar.__exit__(None, None, None)

    def say(self, text: str) -> None:
        if self._bar is not None:
            self._bar.console.print(text)
        else:
            print(text, file=sys.stderr, flush=True)

    def on_event(self, ev: dict) -> None:
        kind = ev["type"]
        if kind == "frame_stored":
            status = self.engine.status()
            name = ev["file"].rsplit("/", 1)[-1]
            if self._bar is not None:
                self._bar.update(self._task, completed=status["captures_stored"], last=name)
            else:
                eta = status["eta_s"]
                print(f"{status['captures_stored']}/{status['captures_total']} {ev['file']}"
                      + (f" ETA {eta:.0f} s" if eta is not None else ""), file=sys.stderr, flush=True)
        elif kind in ("fault", "frame_missing", "frame_corrupt", "invalidated"):
            self.say(f"{kind}: {ev.get('message') or ev.get('shot') or ev.get('shots')}")
        elif kind == "processing_failed":
            self.say(f"processing stopped (the capture goes on; run `btfrig process` later): {ev.get('message')}")
        elif kind == "processing_done":
            failed = ev.get("failed") or {}
            self.say(f"processing: {ev.get('processed')} captures processed, {ev.get('already_done')} already done, "
                     f"{len(failed)} failed" + (f" ({', '.join(sorted(failed)[:5])})" if failed else ""))


def run_status(args: argparse.Namespace) -> int:
    from btfrig.session import Dataset, replay, write_manifest

    try:
        dataset = Dataset.open(args.dataset)
        rig, plan = dataset.load()
        records = dataset.records()
        manifest = write_manifest(dataset, rig, plan, records)
        counts = dataset.summary(replay(records))  # the one replay (btfrig.session.replay)
    except BtfrigError as exc:
        return _error(exc)
    summary = {
        "dataset": str(dataset.root),
        "status": counts.status,
        "captures_stored": counts.captures_done,
        "captures_total": counts.captures_total,
        "darks_stored": counts.darks_done,
        "darks_total": counts.darks_total,
        "to_retake": counts.to_retake,
        "runs": counts.runs,
        "device": manifest["device"],
        "last_fault": manifest["last_fault"],
    }
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['dataset']}: {summary['status']}, {summary['captures_stored']} of {summary['captures_total']} "
          f"captures and {summary['darks_stored']} of {summary['darks_total']} darks stored, {summary['runs']} run(s)")
    if summary["to_retake"]:
        print(f"to retake: {len(summary['to_retake'])} shots (stored, then found in doubt)")
    fault = summary["last_fault"]
    if fault and summary["status"] != "complete":
        print(f"last fault: {fault.get('message')}\n  what to do: {fault.get('todo')}")
    if summary["status"] != "complete":
        print(f"continue with: btfrig session resume {dataset.root}")
    return 0
