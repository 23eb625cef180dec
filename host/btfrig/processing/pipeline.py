"""Processing a dataset: every stored capture through `process_frame` into textures.zarr.

The session's journal says which frames are stored; the processing journal
(DATASET/processing.jsonl, append-only, fsynced per record) says which captures have
been processed, with which calibration, and the SHA-256 of their chunks. So a run

* is idempotent: a capture already processed with the same calibration and the same
  frame (by SHA-256), whose chunks the store still holds byte for byte, is not redone;
  one the journal calls done but the store lacks (deleted, damaged) is redone, and the
  summary says why (`RunSummary.redone`); `redo` asks for captures to be redone;
* resumes after a crash: a chunk written but not journalled is simply redone (same
  bytes), a torn last journal line is ignored;
* reruns with another calibration: captures done with another one are redone, and the
  store and processing.yaml name the calibration used;
* follows a session that is still capturing (`follow=True`): it polls the journal until
  the session's stop record, processing frames as they are stored.

Frames are processed in parallel, on a local process pool or a Dask distributed
cluster (`cluster.py`: checked before anything is written); results come back to this
process, which is the only writer of the store and the journal. At most ``2 × workers`` frames are in flight, so memory is bounded
whatever the dataset's size. The session's start darks make the master dark.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

import btfrig
from btfrig.errors import BtfrigError
from btfrig.planning.kinematics import direction, sample_rotation

from .calibration import Calibration, load_calibration
from .cluster import DaskCluster, LocalPool, scheduler_address
from .dark import MasterDark, master_dark
from .errors import ProcessingError
from .frame import process_frame
from .processing_manifest import PROCESSING_MANIFEST, file_sha256, write_processing_manifest
from .raw import read_exposure_s, read_mosaic
from .registration import HolderMarkers
from .store import (STORE_NAME, check_store, mark_processed, missing_from_store, open_store, set_processed,
                    write_capture, write_metadata)

PROCESSING_JOURNAL = "processing.jsonl"


@dataclass
class Context:
    """What every worker needs (sent once per worker)."""

    calibration: Calibration
    markers: HolderMarkers
    dark: MasterDark | None
    size: int
    tile_size: int
    sample_mm: tuple[float, float]


@dataclass
class Job:
    capture: int
    path: str
    frame_sha256: str
    exposure_s: float
    rotation: np.ndarray


@dataclass
class RunSummary:
    processed: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    failed: dict[int, str] = field(default_factory=dict)
    redone: dict[int, str] = field(default_factory=dict)  # journalled done but processed again: why


_CONTEXT: Context | None = None


def _init_worker(context: Context) -> None:
    global _CONTEXT
    _CONTEXT = context


def run_job(job: Job, context: Context | None = None):
    """Process one capture (in a worker): returns (capture, normtexture f16, tile f16, info) or (capture, error)."""
    ctx = context or _CONTEXT
    try:
        r = process_frame(job.path, ctx.calibration, markers=ctx.markers, sample_rotation_world=job.rotation,
                          exposure_s=job.exposure_s, dark=ctx.dark, size=ctx.size, sample_mm=ctx.sample_mm,
                          tile_size=ctx.tile_size)
    except BtfrigError as exc:
        return job.capture, None, None, {"error": str(exc)}
    return job.capture, r.normtexture.astype(np.float16), r.tile.astype(np.float16), r.info


def _session(root: Path):
    from btfrig.session.dataset import Dataset, SessionState

    ds = Dataset.open(root)
    rig, plan = ds.load()
    records = ds.records()
    # Stopped: the last run's `stop` is the journal's last run record (a resumed run
    # after an earlier run's stop is still capturing).
    runs = [r.get("type") for r in records if r.get("type") in ("start", "stop")]
    return ds, rig, plan, SessionState.from_records(records), bool(runs) and runs[-1] == "stop"


def _processing_state(root: Path) -> dict[int, dict]:
    from btfrig.session.journal import read_journal

    path = root / PROCESSING_JOURNAL
    done: dict[int, dict] = {}
    if not path.exists():
        return done
    for r in read_journal(path).records:
        if r.get("type") == "processed":
            done[int(r["capture"])] = r
        elif r.get("type") == "failed":
            done.pop(int(r["capture"]), None)
    return done


def _session_dark(ds, state) -> tuple[MasterDark | None, list[str]]:
    keys = sorted(k for k in state.stored if k.startswith("dark:start:"))
    if not keys:
        return None, []
    files = [state.stored[k]["file"] for k in keys]
    frames = [read_mosaic(ds.root / f).data for f in files]
    exposure = read_exposure_s(ds.root / files[0])
    return master_dark(frames, exposure_s=exposure or 0.0), files


def _open_executor(context: Context, *, workers: int, scheduler: str | None, timeout_s: float,
                   root: Path, state, cal: Calibration):
    if not scheduler:
        return LocalPool(context, workers=workers, initializer=_init_worker)
    cluster = DaskCluster(scheduler, timeout_s=timeout_s)
    frames = sorted((k, r) for k, r in state.stored.items() if k.startswith("capture:") and r.get("file"))
    frame = None
    if frames:
        rel = frames[0][1]["file"]
        try:
            frame = (rel, (root / rel).stat().st_size)
        except OSError:
            frame = None  # the local read reports it as that capture's failure
    cluster.send(context, root=root, plan_sha256=file_sha256(root / "plan.yaml"), frame=frame,
                 calibration_sha256=cal.sha256)
    return cluster


def _redo_set(redo, plan) -> set[int]:
    """`redo` ("all", or capture indices) checked against the plan."""
    if redo is None:
        return set()
    indices = {c.index for c in plan.captures}
    if redo == "all":
        return indices
    wanted = {int(c) for c in redo}
    unknown = sorted(wanted - indices)
    if unknown:
        raise ProcessingError(f"--redo: capture {unknown[0]} is not in the plan (captures "
                              f"{min(indices)}-{max(indices)})" if indices else "--redo: the plan has no captures")
    return wanted


DEFAULT_SIZE, DEFAULT_TILE_SIZE = 1024, 256


def texture_sizes(plan, size: int | None, tile_size: int | None) -> tuple[int, int]:
    """The normtexture and tile sides: as given, else as the plan asks (`Plan.processing`,
    set by `btfrig plan --from-study` for BTF-R), else 1024 and 256."""
    asked = plan.processing
    return (size if size is not None else asked.size if asked else DEFAULT_SIZE,
            tile_size if tile_size is not None else asked.tile_size if asked else DEFAULT_TILE_SIZE)


def process_dataset(
    dataset: str | Path,
    calibration: str | Path | None = None,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    size: int | None = None,
    tile_size: int | None = None,
    follow: bool = False,
    poll_s: float = 1.0,
    progress: Callable[[int, int], None] | None = None,
    wake: Callable[[], bool] | None = None,
    on_calibration: Callable[[dict], None] | None = None,
    redo=None,
    scheduler_timeout_s: float = 10.0,
) -> RunSummary:
    """Process every stored capture of `dataset` (see the module docstring).

    Parameters
    ----------
    dataset : path
        Relative paths are resolved here, before anything is sent to a worker.
    calibration : path, optional
        A calibration directory; default: the one the dataset was last processed with.
    scheduler : str, keyword-only
        Address of a Dask distributed scheduler (``tcp://HOST:PORT``); default a local
        process pool. The cluster is checked (scheduler, workers, the dataset seen by
        each worker) before anything is written; a `ClusterError` says what failed.
    workers : int, keyword-only
        Local pool size (default: the CPU count).
    size, tile_size : int, keyword-only
        Normtexture and tile side in texels; default what the plan asks
        (`texture_sizes`), else 1024 and 256.
    follow : bool, keyword-only
        Keep going until the session has stopped (process frames as they are stored).
    progress : callable(done, total), keyword-only
    wake : callable, keyword-only
        Instead of `follow`'s polling: called after each pass, it blocks until more
        frames are stored (True: look again) or none will be (False: one last pass,
        then end). The session runner's hand-on (`btfrig process --feed`) uses it.
    on_calibration : callable(dict), keyword-only
        Called once with the calibration used ({name, sha256, directory}).
    redo : "all" or iterable of int, keyword-only
        Captures to process again even though the journal and the store hold them.
        ``"all"`` also replaces a store of another size.
    scheduler_timeout_s : float, keyword-only
        How long the scheduler, and then its first worker, may take to answer.
    """
    root = Path(dataset).expanduser().resolve()
    if not root.is_dir():
        raise ProcessingError(f"{root}: no such dataset folder")
    if calibration:
        calibration_dir = Path(calibration).expanduser().resolve()
        cal = load_calibration(calibration_dir)
    else:
        calibration_dir, cal = _previous_calibration(root)
    ds, rig, plan, state, stopped = _session(root)
    size, tile_size = texture_sizes(plan, size, tile_size)
    redo_set = _redo_set(redo, plan)
    store_path = root / STORE_NAME
    # Read-only checks first: nothing is written until the workers have answered.
    if redo != "all":
        check_store(store_path, captures=len(plan.captures), size=size, tile_size=tile_size)
    if scheduler:
        scheduler_address(scheduler)
    dark, dark_files = _session_dark(ds, state)
    if dark is None:
        dark = cal.dark
    if dark is not None:
        dark.pattern  # computed here once, and sent to the workers with the master
    context = Context(cal, HolderMarkers.from_rig(rig), dark, size, tile_size, tuple(rig.sample.size_mm))
    executor = _open_executor(context, workers=workers or os.cpu_count() or 1, scheduler=scheduler,
                              timeout_s=scheduler_timeout_s, root=root, state=state, cal=cal)
    summary = RunSummary()
    try:
        _run(root, ds, rig, plan, state, stopped, executor, summary, cal=cal, calibration_dir=calibration_dir,
             dark_files=dark_files, size=size, tile_size=tile_size, scheduler=scheduler, redo=redo, redo_set=redo_set,
             follow=follow, poll_s=poll_s, progress=progress, wake=wake, on_calibration=on_calibration)
    finally:
        executor.close()
    return summary


def _run(root, ds, rig, plan, state, stopped, executor, summary, *, cal, calibration_dir, dark_files, size, tile_size,
         scheduler, redo, redo_set, follow, poll_s, progress, wake, on_calibration) -> None:
    """The run itself, once the executor is ready: the store, the journal, the passes."""
    store_path = root / STORE_NAME
    store_existed = store_path.exists()
    joints = list(plan.captures[0].steps) if plan.captures else list(rig.joints)
    calibration_attrs = {"name": cal.name, "sha256": cal.sha256, "directory": os.path.relpath(calibration_dir, root)}
    attrs = {"calibration": calibration_attrs,
             "size": size, "tile_size": tile_size, "sample_mm": list(rig.sample.size_mm),
             "units": "BTF, 1/sr (radiance per unit irradiance on a plane facing the lamp), linear sRGB",
             "convention": "row 0 = sample +y edge, column 0 = sample -x edge; angles Bonn, degrees",
             "software": {"name": "btfrig", "version": btfrig.__version__}}
    store = open_store(store_path, captures=len(plan.captures), size=size, tile_size=tile_size, joints=joints,
                       attrs=attrs, remake=redo == "all")
    journal = _open_journal(root)
    try:
        write_metadata(store, angles_deg=[c.achieved.as_tuple() for c in plan.captures],
                       light_dir=[direction(c.achieved.theta_i, c.achieved.phi_i) for c in plan.captures],
                       view_dir=[direction(c.achieved.theta_o, c.achieved.phi_o) for c in plan.captures],
                       steps=[[c.steps[j] for j in joints] for c in plan.captures],
                       exposure_s=[rig.camera.exposure_s] * len(plan.captures))
        journal.append({"type": "run", "time": time.time(), "calibration": calibration_attrs, "dark_frames": dark_files,
                        "scheduler": scheduler_address(scheduler) if scheduler else "local",
                        "redo": sorted(redo_set) if redo_set else None})
        if on_calibration:
            on_calibration(dict(calibration_attrs))
        held: set[int] = set()  # captures the store holds, checked or written by this run
        queued: set[int] = set()
        last_pass = False
        while True:
            done = _processing_state(root)
            jobs = []
            for c in plan.captures:
                rec = state.stored.get(f"capture:{c.index}")
                if rec is None or c.index in queued:
                    continue
                queued.add(c.index)
                prev = done.get(c.index)
                if prev and prev.get("calibration_sha256") == cal.sha256 and prev.get("frame_sha256") == rec.get("sha256"):
                    if c.index in redo_set:
                        summary.redone[c.index] = "--redo"
                    else:
                        why = missing_from_store(store_path, c.index, prev.get("chunks_sha256"))
                        if why is None:
                            summary.skipped.append(c.index)
                            held.add(c.index)
                            continue
                        summary.redone[c.index] = why if store_existed else f"{STORE_NAME} was missing"
                path = ds.root / rec["file"]
                try:
                    exposure = read_exposure_s(path)
                except ProcessingError:
                    exposure = None  # the worker reads the frame and reports what is wrong with it
                jobs.append(Job(c.index, str(path), rec.get("sha256", ""), exposure or rig.camera.exposure_s,
                                sample_rotation(rig, c.joint_deg)))
            # A flag stands only beside its texture: the captures about to be redone lose theirs first.
            set_processed(store, [j.capture for j in jobs], 0)
            _run_jobs(executor, jobs, store, store_path, journal, cal, summary, progress, len(plan.captures), held)
            if last_pass:
                break
            if wake is not None:
                last_pass = not wake()
            elif not follow or stopped:
                break
            else:
                time.sleep(poll_s)
            ds, rig, plan, state, stopped = _session(root)
        final = {c: r for c, r in _processing_state(root).items() if c in held}
        mark_processed(store, np.array(sorted(final), int))
        write_processing_manifest(root, cal, calibration_dir, final, summary)
    finally:
        journal.close()


def _run_jobs(executor, jobs, store, store_path, journal, cal, summary, progress, total, held: set[int]) -> None:
    in_flight: list = []
    owner: dict = {}
    pending = list(jobs)
    limit = 2 * executor.workers
    while pending or in_flight:
        while pending and len(in_flight) < limit:
            job = pending.pop(0)
            fut = executor.submit(run_job, job)
            owner[fut] = job
            in_flight.append(fut)
        for fut in executor.wait_one(in_flight):
            in_flight.remove(fut)
            job = owner.pop(fut)
            try:
                capture, tex, tile, info = fut.result()
            except Exception as exc:  # noqa: BLE001 - a worker lost beyond Dask's retries: that capture fails, not the run
                capture, tex, tile, info = job.capture, None, None, {
                    "error": f"the worker processing it failed: {type(exc).__name__}: {' '.join(str(exc).split())}"}
            job_sha = job.frame_sha256
            if tex is None:
                summary.failed[capture] = info["error"]
                journal.append({"type": "failed", "capture": capture, "error": info["error"], "time": time.time()})
                continue
            chunks = write_capture(store, store_path, capture, tex, tile)
            set_processed(store, [capture], 1)
            held.add(capture)
            journal.append({"type": "processed", "capture": capture, "frame_sha256": job_sha,
                            "calibration_sha256": cal.sha256, "chunks_sha256": chunks, "info": info, "time": time.time()})
            summary.processed.append(capture)
            if progress:
                progress(len(summary.processed) + len(summary.skipped), total)


def _open_journal(root: Path):
    from btfrig.session.journal import Journal

    if not root.is_dir():
        raise ProcessingError(f"{root}: no such dataset folder")
    return Journal(root / PROCESSING_JOURNAL)


def _previous_calibration(root: Path) -> tuple[Path, Calibration]:
    """The calibration the dataset was last processed with: its directory is recorded
    relative to the dataset (absolute in older datasets), and it must still be the same
    calibration (SHA-256), or processing would silently change what the store holds."""
    import json

    path = root / PROCESSING_MANIFEST
    recorded = json.loads(path.read_text()).get("calibration", {}) if path.exists() else {}
    if not recorded.get("directory"):
        raise ProcessingError(f"{root}: never processed before; give --calibration DIR")
    directory = (root / recorded["directory"]).resolve()
    if not directory.is_dir():
        raise ProcessingError(f"{root}: last processed with calibration {recorded.get('name')!r} at "
                              f"{recorded['directory']} (from the dataset), which is not there; give --calibration DIR")
    cal = load_calibration(directory)
    if recorded.get("sha256") and cal.sha256 != recorded["sha256"]:
        raise ProcessingError(f"{directory}: not the calibration {root.name} was last processed with (SHA-256 "
                              f"{cal.sha256[:12]}…, was {recorded['sha256'][:12]}…); give --calibration {directory} "
                              "to reprocess with it as it is now")
    return directory, cal


