"""dataset.yaml: the manifest, derived from the journal and rewritten atomically.

Nothing in the manifest is new information: `build_manifest` computes it from the
journal records, the plan and the rig file, so a manifest lost or stale after a crash
is rebuilt exactly (`btfrig session status` does). It is YAML in JSON layout (one
capture a line), like plan files: any YAML parser reads it, and the json module reads
it fast.
"""

from __future__ import annotations

import hashlib

import btfrig
from btfrig.atomic_file import write_atomic
from btfrig.config_yaml import dump_json_yaml
from btfrig.planning.plan_file import Plan
from btfrig.rig import Rig

from .dataset import DATASET_FORMAT, Dataset, SessionState, plan_shots


def build_manifest(dataset: Dataset, rig: Rig, plan: Plan, records: list[dict]) -> dict:
    state = SessionState.from_records(records)
    starts = [r for r in records if r.get("type") == "start"]
    first = starts[0] if starts else {}
    poses: dict[str, dict] = {}
    shutters: dict[str, dict] = {}
    for r in records:
        if r.get("type") == "at_pose" and r.get("shot"):
            poses[r["shot"]] = r["counts"]
        elif r.get("type") == "shutter" and r.get("shot"):
            shutters[r["shot"]] = r
    processing = None
    for r in records:
        if r.get("type") == "processing_started":
            processing = {"calibration": r.get("calibration"), "store": "textures.zarr", "status": "running"}
        elif r.get("type") == "processing_done" and processing:
            processing.update(status="done", processed=r.get("processed"), already_done=r.get("already_done"),
                              failed=r.get("failed"))
        elif r.get("type") == "processing_failed":
            processing = processing or {"calibration": None, "store": "textures.zarr"}
            processing.update(status="failed", message=r.get("message"))
    by_index = {c.index: c for c in plan.captures}
    captures, darks = [], []
    for shot in plan_shots(plan, darks=state.darks):
        stored = state.stored.get(shot.key)
        entry = {
            "shot": shot.key,
            "status": "stored" if stored else "pending",
            "steps": shot.steps,
            "achieved_steps": poses.get(shot.key),
            "exposure_s": rig.camera.exposure_s,
            "attempts": (shutters.get(shot.key) or {}).get("attempt"),
            "capture_time": stored.get("capture_time") if stored else None,
            "shutter_time": (shutters.get(shot.key) or {}).get("time"),
            "frame": stored.get("file") if stored else None,
            "sha256": stored.get("sha256") if stored else None,
            "camera_file": stored.get("camera_file") if stored else None,
        }
        if shot.kind == "capture":
            cap = by_index[shot.capture]
            entry = {"index": cap.index, "light_index": cap.light_index, "view_index": cap.view_index,
                     "requested": cap.requested.model_dump(), "achieved": cap.achieved.model_dump(), **entry}
            captures.append(entry)
        else:
            darks.append(entry)
    stored_n = sum(1 for c in captures if c["status"] == "stored")
    return {
        "format": DATASET_FORMAT,
        "dataset_id": first.get("dataset_id"),
        "software": {"name": "btfrig", "version": btfrig.__version__},
        "created": first.get("time"),
        "rig": {"name": rig.name, "file": "rig.yaml", "sha256": rig.sha256},
        "plan": {"file": "plan.yaml", "sha256": hashlib.sha256(dataset.plan_path.read_bytes()).hexdigest(),
                 "scheme": plan.scheme, "captures": len(plan.captures)},
        "device": state.device,
        # the calibration the frames were processed with while capturing ({name, sha256, directory})
        "calibration": processing["calibration"] if processing else None,
        "processing": processing,
        "status": "complete" if state.complete else ("in_progress" if starts else "new"),
        "runs": state.runs,
        "captures_stored": stored_n,
        "journal": {"file": "journal.jsonl", "records": len(records)},
        "last_fault": state.last_fault,
        "darks": darks,
        "captures": captures,
    }


def write_manifest(dataset: Dataset, rig: Rig, plan: Plan, records: list[dict]) -> dict:
    manifest = build_manifest(dataset, rig, plan, records)
    write_atomic(dataset.manifest_path, dump_json_yaml(manifest).encode())
    return manifest
