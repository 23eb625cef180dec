"""Frames by role -> one calibration part written to CALIBRATION_DIR, with its quality
figures. The `--frames` path of `btfrig calibrate` and the interactive sessions share it,
so a part made either way is the same file with the same checks (a poor part raises
`CalibrationRefused` naming why, and nothing is written)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from btfrig.errors import BtfrigError
from btfrig.rig import Rig


def _need(frames: dict[str, list[Path]], role: str, where: str) -> list[Path]:
    files = frames.get(role) or []
    if not files:
        raise BtfrigError(f"{where}/{role}: no frames (the {role} frames of this calibration go there)")
    return files


def dark_figures(dark) -> dict:
    """The master dark's statistics: its level and spread (DN above black), hot pixels."""
    data = dark.data
    return {"frames": dark.frames, "exposure_s": dark.exposure_s, "mean_dn": round(float(np.mean(data)), 3),
            "median_dn": round(float(np.median(data)), 3), "std_dn": round(float(np.std(data)), 3),
            "hot_pixels": int(dark.hot.sum()), "hot_fraction": round(float(dark.hot.mean()), 7)}


def make_part(kind: str, frames: dict[str, list[Path]], out: Path, rig: Rig, *, light_deg: float | None = None,
              albedo: float = 0.9, home_joint_deg: dict[str, float] | None = None,
              where: str = "FRAMES") -> tuple[Path, dict]:
    """Make and write part `kind` from `frames` ({role: [paths]}); returns (file, figures)."""
    from btfrig.processing import calibrate as C
    from btfrig.processing.calibration import master_dark_bytes, write_part

    light = rig.min_light_angle_deg if light_deg is None else light_deg
    out = Path(out)
    if kind == "geometry":
        cal = C.geometry_from_frames(_need(frames, "charuco", where), _need(frames, "home", where)[0], rig,
                                     home_joint_deg=home_joint_deg)
        payload = cal.to_dict()
        figures = {"rms_px": payload["rms_px"], "views": payload["views"], "coverage": payload["coverage"],
                   "per_view_rms_px": payload["per_view_rms_px"]}
    elif kind == "flat":
        payload = C.flat_from_frames(_need(frames, "white", where), rig, light_alpha_deg=light, albedo=albedo)
        figures = {"rms_residual": payload["flat"]["rms_residual"], "light_intensity": payload["light_intensity"],
                   "frames": payload["frames"]}
    elif kind == "colour":
        flat_file = out / "flat.json"
        if not flat_file.exists():
            raise BtfrigError(f"{flat_file}: missing; the colour matrix is measured relative to the white card: "
                              f"run `btfrig calibrate flat --out {out}` first")
        payload = C.colour_from_frames(_need(frames, "colorchecker", where)[0], json.loads(flat_file.read_text()))
        figures = {"delta_e2000_mean": payload["delta_e2000_mean"], "delta_e2000_max": payload["delta_e2000_max"],
                   "delta_e2000": payload["delta_e2000"]}
    elif kind == "dark":
        dark = C.dark_from_frames(_need(frames, "dark", where))
        payload = master_dark_bytes(dark)
        figures = dark_figures(dark)
    else:
        raise BtfrigError(f"calibration kind {kind!r}: expected geometry, colour, flat or dark")
    return write_part(out, kind, payload), figures


def check_ready(kind: str, out: str | Path) -> None:
    """Refuses, before anything is shot, a part whose prerequisites are missing."""
    flat_file = Path(out) / "flat.json"
    if kind == "colour" and not flat_file.exists():
        raise BtfrigError(f"{flat_file}: missing; the colour matrix is measured relative to the white card: "
                          f"run `btfrig calibrate flat --out {out}` first")
