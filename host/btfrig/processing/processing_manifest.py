"""processing.yaml, the processing manifest: the calibration used, every capture's
result, and the SHA-256 of every file of the dataset (written atomically, after each run).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Iterator

import btfrig
from btfrig.atomic_file import write_atomic
from btfrig.config_yaml import dump_json_yaml

from .store import STORE_NAME

PROCESSING_MANIFEST = "processing.yaml"


def file_sha256(path: Path) -> str:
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
    return {rel: known.get(rel) or file_sha256(p) for p in dataset_files(root) if (rel := str(p.relative_to(root)))}


def write_processing_manifest(root: Path, cal, calibration_dir: Path, done: dict[int, dict], summary) -> dict:
    """processing.yaml: the calibration used, every capture's result, and a SHA-256 of every file."""
    captures = {str(c): {"registration": r["info"].get("registration"), "dark_k": r["info"].get("dark_k"),
                         "obliquity_deg": r["info"].get("obliquity_deg"), "markers_found": r["info"].get("markers_found"),
                         "frame_sha256": r.get("frame_sha256"), "chunks_sha256": r.get("chunks_sha256"),
                         "calibration_sha256": r.get("calibration_sha256")}
                for c, r in sorted(done.items())}
    manifest = {
        "format": "btfrig-processing/1",
        "software": {"name": "btfrig", "version": btfrig.__version__},
        "calibration": {"name": cal.name, "directory": os.path.relpath(calibration_dir, root), "sha256": cal.sha256},
        "store": STORE_NAME,
        "processed": len([c for c in done.values() if c.get("calibration_sha256") == cal.sha256]),
        "failed": {str(k): v for k, v in sorted(summary.failed.items())},
        "captures": captures,
        "files": _file_hashes(root, done),
    }
    write_atomic(root / PROCESSING_MANIFEST, dump_json_yaml(manifest).encode())
    return manifest
