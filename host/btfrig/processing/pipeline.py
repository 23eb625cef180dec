"""Processing a dataset: every stored capture through `process_frame` into textures.zarr.

The session's journal says which frames are stored; the processing journal
(DATASET/processing.jsonl, append-only, fsynced per record) says which captures have
been processed, with which calibration, and the SHA-256 of their chunks. So a run

* is idempotent: a capture already processed with the same calibration and the same
  frame (by SHA-256) is not redone;
* resumes after a crash: a chunk written but not journalled is simply redone (same
  bytes), a torn last journal line is ignored;
* reruns with another calibration: captures done with another one are redone, and the
  store and processing.yaml name the calibration used;
* follows a session that is still capturing (`follow=True`): it polls the journal until
  the session's stop record, processing frames as they are stored.

Frames are processed in parallel, on a local process pool or a Dask distributed
cluster; results come back to this process, which is the only writer of the store and
the journal. At most ``2 × workers`` frames are in flight, so memory is bounded
whatever the dataset's size. The session's start darks make the master dark.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

import btfrig
from btfrig.errors import BtfrigError
from btfrig.atomic_file import write_atomic
from btfrig.config_yaml import dump_json_yaml
from btfrig.planning.kinematics import direction, sample_rotation

from .calibration import Calibration, load_calibration
from .dark import MasterDark, master_dark
from .errors import ProcessingError
from .frame import process_frame
from .raw import read_exposure_s, read_mosaic
from .registration import HolderMarkers
from .store import STORE_NAME, mark_processed, open_store, write_capture, write_metadata

PROCESSING_JOURNAL = "processing.jsonl"
PROCESSING_MANIFEST = "processing.yaml"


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


class _Executor:
    """A local process pool or a Dask cluster behind one submit/as-completed interface."""

    def __init__(self, context: Context, *, workers: int, scheduler: str | None) -> None:
        self.scheduler = scheduler
        if scheduler:
            from distributed import Client

            self.client = Client(scheduler)
            self.ctx = self.client.scatter(context, broadcast=True)
        else:
            # forkserver, not fork: rawpy (LibRaw with OpenMP) can deadlock in a forked child.
            self.pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(context,),
                                            mp_context=multiprocessing.get_context("forkserver"))
        self.workers = workers if not scheduler else max(1, len(self.client.scheduler_info().get("workers", {})))

    def submit(self, job: Job):
        if self.scheduler:
            return self.client.submit(run_job, job, self.ctx, pure=False)
        return self.pool.submit(run_job, job)

    def wait_one(self, futures: list):
        if self.scheduler:
            from distributed import wait

            done, _ = wait(futures, return_when="FIRST_COMPLETED")
        else:
            from concurrent.futures import FIRST_COMPLETED, wait

            done, _ = wait(futures, return_when=FIRST_COMPLETED)
        return list(done)

    def close(self) -> None:
        if self.scheduler:
            self.client.close()
        else:
            self.pool.shutdown()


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
) -> RunSummary:
    """Process every stored capture of `dataset` (see the module docstring).

    Parameters
    ----------
    dataset : path
    calibration : path, optional
        A calibration directory; default: the one the dataset was last processed with.
    scheduler : str, keyword-only
        Address of a Dask distributed scheduler; default a local process pool.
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
    """
    root = Path(dataset)
    calibration_dir = Path(calibration) if calibration else _previous_calibration(root)
    cal = load_calibration(calibration_dir)
    journal = _open_journal(root)
    summary = RunSummary()
    try:
        ds, rig, plan, state, stopped = _session(root)
        size, tile_size = texture_sizes(plan, size, tile_size)
        dark, dark_files = _session_dark(ds, state)
        if dark is None:
            dark = cal.dark
        if dark is not None:
            dark.pattern  # computed here once, and sent to the workers with the master
        context = Context(cal, HolderMarkers.from_rig(rig), dark, size, tile_size, tuple(rig.sample.size_mm))
        joints = list(plan.captures[0].steps) if plan.captures else list(rig.joints)
        store_path = root / STORE_NAME
        attrs = {"calibration": {"name": cal.name, "sha256": cal.sha256, "directory": str(calibration_dir)},
                 "size": size, "tile_size": tile_size, "sample_mm": list(rig.sample.size_mm),
                 "units": "BTF, 1/sr (radiance per unit irradiance on a plane facing the lamp), linear sRGB",
                 "convention": "row 0 = sample +y edge, column 0 = sample -x edge; angles Bonn, degrees",
                 "software": {"name": "btfrig", "version": btfrig.__version__}}
        store = open_store(store_path, captures=len(plan.captures), size=size, tile_size=tile_size, joints=joints, attrs=attrs)
        write_metadata(store, angles_deg=[c.achieved.as_tuple() for c in plan.captures],
                       light_dir=[direction(c.achieved.theta_i, c.achieved.phi_i) for c in plan.captures],
                       view_dir=[direction(c.achieved.theta_o, c.achieved.phi_o) for c in plan.captures],
                       steps=[[c.steps[j] for j in joints] for c in plan.captures],
                       exposure_s=[rig.camera.exposure_s] * len(plan.captures))
        journal.append({"type": "run", "time": time.time(), "calibration": attrs["calibration"], "dark_frames": dark_files,
                        "scheduler": scheduler or "local"})
        if on_calibration:
            on_calibration(dict(attrs["calibration"]))
        n_workers = workers or os.cpu_count() or 1
        executor = _Executor(context, workers=n_workers, scheduler=scheduler)
        try:
            queued: set[int] = set()
            last_pass = False
            while True:
                done = _processing_state(root)
                jobs = []
                for c in plan.captures:
                    rec = state.stored.get(f"capture:{c.index}")
                    if rec is None or c.index in queued:
                        continue
                    prev = done.get(c.index)
                    if prev and prev.get("calibration_sha256") == cal.sha256 and prev.get("frame_sha256") == rec.get("sha256"):
                        summary.skipped.append(c.index)
                        queued.add(c.index)
                        continue
                    path = ds.root / rec["file"]
                    try:
                        exposure = read_exposure_s(path)
                    except ProcessingError:
                        exposure = None  # the worker reads the frame and reports what is wrong with it
                    jobs.append(Job(c.index, str(path), rec.get("sha256", ""), exposure or rig.camera.exposure_s,
                                    sample_rotation(rig, c.joint_deg)))
                    queued.add(c.index)
                _run_jobs(executor, jobs, store, store_path, journal, cal, summary, progress, len(plan.captures))
                if last_pass:
                    break
                if wake is not None:
                    last_pass = not wake()
                elif not follow or stopped:
                    break
                else:
                    time.sleep(poll_s)
                ds, rig, plan, state, stopped = _session(root)
        finally:
            executor.close()
        final = _processing_state(root)
        mark_processed(store, np.array(sorted(c for c, r in final.items() if r.get("calibration_sha256") == cal.sha256), int))
        write_processing_manifest(root, cal, calibration_dir, final, summary)
    finally:
        journal.close()
    return summary


def _run_jobs(executor, jobs, store, store_path, journal, cal, summary, progress, total) -> None:
    in_flight: list = []
    pending = list(jobs)
    limit = 2 * executor.workers
    while pending or in_flight:
        while pending and len(in_flight) < limit:
            in_flight.append(executor.submit(pending.pop(0)))
        for fut in executor.wait_one(in_flight):
            in_flight.remove(fut)
            capture, tex, tile, info = fut.result()
            job_sha = next((j.frame_sha256 for j in jobs if j.capture == capture), "")
            if tex is None:
                summary.failed[capture] = info["error"]
                journal.append({"type": "failed", "capture": capture, "error": info["error"], "time": time.time()})
                continue
            chunks = write_capture(store, store_path, capture, tex, tile)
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


def _previous_calibration(root: Path) -> Path:
    import json

    path = root / PROCESSING_MANIFEST
    if path.exists():
        d = json.loads(path.read_text())
        if d.get("calibration", {}).get("directory"):
            return Path(d["calibration"]["directory"])
    raise ProcessingError(f"{root}: never processed before; give --calibration DIR")


def _file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def dataset_files(root: Path) -> Iterator[Path]:
    """Every regular file of the dataset except the manifests that list them."""
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name not in (PROCESSING_MANIFEST, "dataset.yaml") and not p.name.startswith("."):
            yield p


def _file_hashes(root: Path, done: dict[int, dict]) -> dict[str, str]:
    """SHA-256 of every file: frames as the session journalled them when it stored them
    (re-reading 6561 RAW files per run would dominate), chunks as processing wrote them,
    everything else read now."""
    from btfrig.session.journal import read_journal
    from .store import chunk_path

    known: dict[str, str] = {}
    for r in read_journal(root / "journal.jsonl").records:
        if r.get("type") == "frame_stored" and r.get("file") and r.get("sha256"):
            known[r["file"]] = r["sha256"]
    for c, r in done.items():
        for array, sha in (r.get("chunks_sha256") or {}).items():
            known[str(chunk_path(STORE_NAME, array, c))] = sha
    return {rel: known.get(rel) or _file_sha256(p) for p in dataset_files(root) if (rel := str(p.relative_to(root)))}


def write_processing_manifest(root: Path, cal: Calibration, calibration_dir: Path, done: dict[int, dict], summary: RunSummary) -> dict:
    """processing.yaml: the calibration used, every capture's result, and a SHA-256 of every file."""
    captures = {str(c): {"registration": r["info"].get("registration"), "dark_k": r["info"].get("dark_k"),
                         "obliquity_deg": r["info"].get("obliquity_deg"), "markers_found": r["info"].get("markers_found"),
                         "frame_sha256": r.get("frame_sha256"), "chunks_sha256": r.get("chunks_sha256"),
                         "calibration_sha256": r.get("calibration_sha256")}
                for c, r in sorted(done.items())}
    manifest = {
        "format": "btfrig-processing/1",
        "software": {"name": "btfrig", "version": btfrig.__version__},
        "calibration": {"name": cal.name, "directory": str(calibration_dir), "sha256": cal.sha256},
        "store": STORE_NAME,
        "processed": len([c for c in done.values() if c.get("calibration_sha256") == cal.sha256]),
        "failed": {str(k): v for k, v in sorted(summary.failed.items())},
        "captures": captures,
        "files": _file_hashes(root, done),
    }
    write_atomic(root / PROCESSING_MANIFEST, dump_json_yaml(manifest).encode())
    return manifest
