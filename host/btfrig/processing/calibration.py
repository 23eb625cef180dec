"""A calibration directory: one camera + lens (geometry), one light (flat field, intensity),
one colour matrix, optionally a master dark; files written atomically, read back here.

    CALIBRATION_DIR/
      calibration.yaml   what is in it, when it was made, quality figures, SHA-256 of each file
      geometry.json      camera matrix, distortion, RMS, coverage, the camera's pose in the rig
      flat.json          flat-field polynomial, light intensity per channel (DN/s per unit reflectance)
      colour.json        3×3 colour matrix, ΔE2000 per patch
      dark.npz           master dark and hot-pixel map (when `btfrig calibrate dark` was run)
"""

from __future__ import annotations

import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from btfrig.atomic_file import write_atomic

from .colour import ColourCalibration
from .dark import MasterDark
from .errors import ProcessingError
from .flat import FlatField
from .geometry import GeometryCalibration

PARTS = ("geometry", "flat", "colour", "dark")


@dataclass
class Calibration:
    """What `process_frame` needs from a calibration directory."""

    geometry: GeometryCalibration
    flat: FlatField
    light_intensity: np.ndarray  # (3,) DN per second per unit reflectance, camera RGB
    colour: ColourCalibration
    dark: MasterDark | None = None
    name: str = ""
    sha256: str = ""  # of the files it was read from (their hashes, sorted)


def _read_json(path: Path) -> dict:
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise ProcessingError(f"{path}: missing; run `btfrig calibrate {path.stem} --out {path.parent}`") from None
    except json.JSONDecodeError as exc:
        raise ProcessingError(f"{path}: line {exc.lineno}: not valid JSON ({exc.msg})") from None


def write_part(directory: str | Path, part: str, payload: dict | bytes) -> Path:
    """Write one part of a calibration (JSON dict or .npz bytes) and update calibration.yaml."""
    d = Path(directory)
    d.mkdir(parents=True, exist_ok=True)
    name = f"{part}.npz" if part == "dark" else f"{part}.json"
    data = payload if isinstance(payload, bytes) else (json.dumps(payload, indent=1, sort_keys=True) + "\n").encode()
    write_atomic(d / name, data)
    _write_index(d)
    return d / name


def _write_index(d: Path) -> None:
    import yaml

    files = {}
    for part in PARTS:
        for name in (f"{part}.json", f"{part}.npz"):
            p = d / name
            if p.exists():
                files[part] = {"file": name, "sha256": hashlib.sha256(p.read_bytes()).hexdigest()}
    quality = {}
    if "geometry" in files:
        g = json.loads((d / "geometry.json").read_text())
        quality["geometry"] = {"rms_px": g["rms_px"], "views": g["views"], "coverage": g["coverage"]}
        if g.get("principal_point_sd_px"):
            quality["geometry"]["principal_point_sd_px"] = g["principal_point_sd_px"]
    if "colour" in files:
        c = json.loads((d / "colour.json").read_text())
        quality["colour"] = {"delta_e2000_mean": c["delta_e2000_mean"], "delta_e2000_max": c["delta_e2000_max"]}
    if "flat" in files:
        f = json.loads((d / "flat.json").read_text())
        quality["flat"] = {"rms_residual": f["flat"]["rms_residual"], "light_intensity": f["light_intensity"]}
    if "dark" in files:
        dark = read_master_dark(d / "dark.npz")
        quality["dark"] = {"frames": dark.frames, "exposure_s": dark.exposure_s,
                           "median_dn": round(float(np.median(dark.data)), 3), "hot_pixels": int(dark.hot.sum())}
    index = {"format": "btfrig-calibration/1", "name": d.name, "files": files, "quality": quality,
             "sha256": calibration_digest(files)}
    write_atomic(d / "calibration.yaml", yaml.safe_dump(index, sort_keys=False).encode())


def calibration_digest(files: dict) -> str:
    h = hashlib.sha256()
    for part in sorted(files):
        h.update(f"{part}:{files[part]['sha256']}\n".encode())
    return h.hexdigest()


def master_dark_bytes(dark: MasterDark) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, data=dark.data, hot=dark.hot, exposure_s=dark.exposure_s, frames=dark.frames)
    return buf.getvalue()


def read_master_dark(path: str | Path) -> MasterDark:
    try:
        with np.load(path) as z:
            return MasterDark(z["data"].astype(np.float32), z["hot"].astype(bool), float(z["exposure_s"]), int(z["frames"]))
    except (OSError, KeyError, ValueError) as exc:
        raise ProcessingError(f"{path}: not a master dark ({exc})") from None


def load_calibration(directory: str | Path) -> Calibration:
    """Read a calibration directory; a missing or malformed part is an error naming its file."""
    d = Path(directory)
    if not d.is_dir():
        raise ProcessingError(f"{d}: no such calibration directory")
    geometry = GeometryCalibration.from_dict(_read_json(d / "geometry.json"))
    flat_d = _read_json(d / "flat.json")
    colour = ColourCalibration.from_dict(_read_json(d / "colour.json"))
    dark = read_master_dark(d / "dark.npz") if (d / "dark.npz").exists() else None
    files = {}
    for part in PARTS:
        for name in (f"{part}.json", f"{part}.npz"):
            if (d / name).exists():
                files[part] = {"sha256": hashlib.sha256((d / name).read_bytes()).hexdigest()}
    try:
        flat = FlatField.from_dict(flat_d["flat"])
        light = np.asarray(flat_d["light_intensity"], float)
    except KeyError as exc:
        raise ProcessingError(f"{d / 'flat.json'}: missing field {exc}") from None
    return Calibration(geometry, flat, light, colour, dark, d.name, calibration_digest(files))
