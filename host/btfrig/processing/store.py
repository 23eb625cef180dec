"""The texture store: DATASET/textures.zarr, one chunk per capture.

    textures.zarr/
      textures     [capture, y, x, channel] float16  normtextures (BTF, 1/sr, linear sRGB)
      tiles        [capture, y, x, channel] float16  the tileable 256² crops
      angles_deg   [capture, 4] float64   achieved θi, φi, θo, φo (Bonn convention)
      light_dir    [capture, 3] float64   achieved ωi, sample frame
      view_dir     [capture, 3] float64   achieved ωo, sample frame
      steps        [capture, joint] int64 the pose in microsteps (joint names in attrs)
      exposure_s   [capture] float64
      processed    [capture] uint8        1 only while the capture's texture is in the store

Any tool opens it with ``zarr.open_group(path)`` or ``dask.array.from_zarr(path,
component="textures")``. zarr writes every chunk through a temporary file and a rename;
`write_capture` also fsyncs the chunk before returning, so a capture that the
processing journal calls done is on disk. The journal alone is not trusted, though:
`missing_from_store` checks that the chunks it names are there with the bytes it
hashed, so a store deleted or damaged behind the journal's back is redone, never
reported done over zeros (zarr reads a missing chunk as its fill value).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from .errors import ProcessingError

STORE_NAME = "textures.zarr"


def check_store(path: str | Path, *, captures: int, size: int, tile_size: int) -> bool:
    """Whether the store at `path` exists (read only); a ProcessingError if it has another shape."""
    import zarr

    path = Path(path)
    if not path.exists():
        return False
    try:
        root = zarr.open_group(str(path), mode="r")
        shape, tiles = root["textures"].shape, root["tiles"].shape
    except Exception as exc:  # noqa: BLE001 - zarr raises several kinds for a folder that is not its store
        raise ProcessingError(f"{path}: not a texture store ({' '.join(str(exc).split()) or type(exc).__name__}); "
                              "give --redo all to make it anew") from None
    if shape != (captures, size, size, 3) or tiles[1] != tile_size:
        raise ProcessingError(f"{path}: holds {shape[0]} textures of {shape[1]}², this run makes {captures} of "
                              f"{size}²; give --size {shape[1]} to add to it, or --redo all to make it anew")
    return True


def open_store(path: str | Path, *, captures: int, size: int, tile_size: int, joints: list[str], attrs: dict,
               remake: bool = False) -> "object":
    """Open (or create) the store for `captures` captures. `remake`: a store of another
    shape (or no store at all) is replaced by an empty one; otherwise it is refused."""
    import shutil

    import zarr

    path = Path(path)
    if remake:
        try:
            check_store(path, captures=captures, size=size, tile_size=tile_size)
        except ProcessingError:
            shutil.rmtree(path)
    else:
        check_store(path, captures=captures, size=size, tile_size=tile_size)
    root = zarr.open_group(str(path), mode="a")
    if "textures" not in root:
        root.create_array("textures", shape=(captures, size, size, 3), chunks=(1, size, size, 3), dtype="float16", fill_value=0)
        root.create_array("tiles", shape=(captures, tile_size, tile_size, 3), chunks=(1, tile_size, tile_size, 3),
                          dtype="float16", fill_value=0)
        root.create_array("angles_deg", shape=(captures, 4), chunks=(captures, 4), dtype="float64", fill_value=np.nan)
        root.create_array("light_dir", shape=(captures, 3), chunks=(captures, 3), dtype="float64", fill_value=np.nan)
        root.create_array("view_dir", shape=(captures, 3), chunks=(captures, 3), dtype="float64", fill_value=np.nan)
        root.create_array("steps", shape=(captures, len(joints)), chunks=(captures, len(joints)), dtype="int64", fill_value=0)
        root.create_array("exposure_s", shape=(captures,), chunks=(captures,), dtype="float64", fill_value=np.nan)
        root.create_array("processed", shape=(captures,), chunks=(captures,), dtype="uint8", fill_value=0)
    root.attrs.update({**attrs, "joints": list(joints)})
    return root


def write_metadata(root, *, angles_deg, light_dir, view_dir, steps, exposure_s) -> None:
    """The per-capture direction, step and exposure arrays (written whole: they are small)."""
    root["angles_deg"][:] = np.asarray(angles_deg, float)
    root["light_dir"][:] = np.asarray(light_dir, float)
    root["view_dir"][:] = np.asarray(view_dir, float)
    root["steps"][:] = np.asarray(steps, np.int64)
    root["exposure_s"][:] = np.asarray(exposure_s, float)


def chunk_path(store_path: str | Path, array: str, capture: int) -> Path:
    """The file of capture `capture`'s chunk of `array` (zarr v3 default chunk key encoding)."""
    return Path(store_path) / array / "c" / str(capture) / "0" / "0" / "0"


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_capture(root, store_path: str | Path, capture: int, normtexture: np.ndarray, tile: np.ndarray) -> dict:
    """Write one capture's chunks durably; return the SHA-256 of each chunk file."""
    root["textures"][capture] = normtexture.astype(np.float16)
    root["tiles"][capture] = tile.astype(np.float16)
    out = {}
    for array in ("textures", "tiles"):
        p = chunk_path(store_path, array, capture)
        _fsync(p)
        _fsync(p.parent)
        out[array] = hashlib.sha256(p.read_bytes()).hexdigest()
    return out


def missing_from_store(store_path: str | Path, capture: int, chunks_sha256: dict | None) -> str | None:
    """Why the store does not hold the chunks the processing journal recorded for
    `capture` (None: it holds them, byte for byte)."""
    if not chunks_sha256 or set(chunks_sha256) != {"textures", "tiles"}:
        return "the processing journal has no chunk hashes for it"
    for array, sha in sorted(chunks_sha256.items()):
        p = chunk_path(store_path, array, capture)
        try:
            with open(p, "rb") as f:
                got = hashlib.file_digest(f, "sha256").hexdigest()
        except FileNotFoundError:
            return f"{Path(store_path).name} holds no {array} chunk for it"
        if got != sha:
            return f"its {array} chunk in {Path(store_path).name} is not the one processed"
    return None


def set_processed(root, captures, value: int) -> None:
    """Set the processed flag of `captures` (1 only after their chunks are written)."""
    captures = np.asarray(sorted(captures), int)
    if captures.size:
        flags = np.asarray(root["processed"][:])
        flags[captures] = value
        root["processed"][:] = flags


def mark_processed(root, captures: np.ndarray) -> None:
    """Flag exactly `captures` (those the store was checked to hold) as processed."""
    flags = np.zeros(root["processed"].shape, np.uint8)
    flags[np.asarray(captures, int)] = 1
    root["processed"][:] = flags
