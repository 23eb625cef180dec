"""Calibration frames -> calibration parts (the work behind `btfrig calibrate`).

Each function takes the frames a short calibration session shot (file paths) and
returns the part's dict as written to the calibration directory, quality figures
included, or raises `CalibrationRefused` saying why the frames are not good enough.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from btfrig.planning.kinematics import camera_direction_world, light_direction_world, sample_rotation

from .colour import calibrate_colour, find_colorchecker, patch_means, srgb_preview
from .dark import master_dark
from .errors import CalibrationRefused
from .flat import FlatField, fit_flat_field, light_intensity
from .frame import find_markers
from .geometry import CharucoBoardSpec, GeometryCalibration, calibrate_geometry, detect_charuco
from .raw import demosaic, read_exposure_s, read_mosaic
from .registration import HolderMarkers, marker_centre


def _exposure(path, given: float | None) -> float:
    value = given if given is not None else read_exposure_s(path)
    if value is None or not value > 0:
        raise CalibrationRefused(f"{path}: no exposure time in the file; give it explicitly")
    return float(value)


def _grey8(path) -> tuple[np.ndarray, tuple[int, int]]:
    m = read_mosaic(path)
    g = demosaic(m.data, m.pattern)[..., 1]
    top = float(np.percentile(g, 99.5)) or 1.0
    return (np.clip(g / top, 0, 1) * 255 + 0.5).astype(np.uint8), (m.data.shape[1], m.data.shape[0])


def geometry_from_frames(charuco_paths, holder_home_path, rig, *, spec: CharucoBoardSpec = CharucoBoardSpec(),
                         home_joint_deg: dict[str, float] | None = None, **limits) -> GeometryCalibration:
    """Intrinsics from ChArUco frames, plus the camera's pose in the rig frame from one
    frame of the holder at `home_joint_deg` (default: every joint at 0)."""
    views, size = [], None
    for p in charuco_paths:
        g8, size = _grey8(p)
        views.append(detect_charuco(g8, spec))
    if size is None:
        raise CalibrationRefused("geometry: no ChArUco frames")
    cal = calibrate_geometry(views, size, spec=spec, **limits)
    markers = HolderMarkers.from_rig(rig)
    found = find_markers(read_mosaic(holder_home_path), markers)
    if len(found) != len(markers.ids):
        raise CalibrationRefused(f"geometry: {holder_home_path}: {len(found)} of {len(markers.ids)} holder markers found "
                                 "at the home pose; the camera's pose in the rig needs all four")
    joints = home_joint_deg or {j: 0.0 for j in rig.joints}
    r_ws = sample_rotation(rig, joints)
    obj = np.column_stack([markers.centres_mm / 1000.0, np.zeros(4)]) @ r_ws.T  # world metres
    img = np.array([marker_centre(found[i]) for i in markers.ids])
    ok, rvec, tvec = cv2.solvePnP(obj, img, cal.camera_matrix, cal.dist_coeffs, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise CalibrationRefused(f"geometry: {holder_home_path}: the camera's pose could not be solved from the markers")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, cal.camera_matrix, cal.dist_coeffs, rvec, tvec)
    r_cw, _ = cv2.Rodrigues(rvec)
    axis_world = -r_cw.T @ np.array([0.0, 0.0, 1.0])  # from the sample towards the camera
    expected = camera_direction_world(rig)
    off = math.degrees(math.acos(float(np.clip(axis_world @ expected, -1, 1))))
    if off > 5.0:
        raise CalibrationRefused(f"geometry: the camera looks {off:.1f}° away from the rig file's camera.direction")
    cal.world_to_camera_rvec, cal.world_to_camera_tvec = rvec.ravel(), tvec.ravel()
    return cal


def dark_from_frames(paths, *, exposure_s: float | None = None, max_lit_fraction: float = 0.01):
    """A master dark from lens-capped frames of one exposure. Refused when light reached
    the sensor: the master's 99th percentile above `max_lit_fraction` of full scale (a
    lit scene fills far more than 1 % of the frame; dark current and hot pixels do not)."""
    paths = list(paths)
    if not paths:
        raise CalibrationRefused("dark: no dark frames")
    mosaics = [read_mosaic(p) for p in paths]
    dark = master_dark([m.data for m in mosaics], exposure_s=_exposure(paths[0], exposure_s))
    p99 = float(np.percentile(dark.data, 99))
    if p99 > max_lit_fraction * mosaics[0].white_dn:
        raise CalibrationRefused(f"dark: {paths[0]}: light reaches the sensor (99th percentile {p99:.0f} DN above "
                                 f"black, {p99 / mosaics[0].white_dn:.1%} of full scale; at most "
                                 f"{max_lit_fraction:.0%}): is the lens cap on?")
    return dark


def flat_from_frames(white_paths, rig, *, light_alpha_deg: float, albedo: float, exposure_s: float | None = None,
                     order: int = 4) -> dict:
    """Flat field and light intensity from white-card frames (card facing the camera, at the sample)."""
    paths = list(white_paths)
    if not paths:
        raise CalibrationRefused("flat: no white-card frames")
    ms = [read_mosaic(p) for p in paths]
    mean = sum(m.data for m in ms) / len(ms)
    rgb = demosaic(mean, ms[0].pattern)
    flat = fit_flat_field(rgb, order=order, white_dn=ms[0].white_dn)
    cos_i = float(light_direction_world(rig, light_alpha_deg) @ camera_direction_world(rig))
    t = _exposure(paths[0], exposure_s)
    intensity = light_intensity(flat, exposure_s=t, albedo=albedo, cos_incidence=cos_i)
    return {"flat": flat.to_dict(), "light_intensity": intensity.tolist(), "white_albedo": albedo,
            "light_alpha_deg": light_alpha_deg, "cos_incidence": cos_i, "exposure_s": t, "frames": len(paths)}


def colour_from_frames(checker_path, flat_part: dict, *, exposure_s: float | None = None, **limits) -> dict:
    """Colour matrix from a ColorChecker frame shot like the white card (same place, same light)."""
    m = read_mosaic(checker_path)
    rgb = demosaic(m.data, m.pattern)
    flat = FlatField.from_dict(flat_part["flat"])
    h, w = rgb.shape[:2]
    yy, xx = np.mgrid[0:h:16, 0:w:16]
    gain = cv2.resize(flat.gain(xx.astype(float), yy.astype(float)), (w, h), interpolation=cv2.INTER_LINEAR)
    t = _exposure(checker_path, exposure_s)
    per_reflectance = rgb / gain / (np.asarray(flat_part["light_intensity"], np.float32) * t * flat_part["cos_incidence"])
    patches = find_colorchecker(srgb_preview(per_reflectance))
    measured = patch_means(per_reflectance, patches)
    cal = calibrate_colour(measured, **limits)
    return {**cal.to_dict(), "measured_camera_rgb": measured.tolist(), "frame": str(checker_path)}
