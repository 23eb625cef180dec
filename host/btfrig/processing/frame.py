"""One frame through every step: RAW -> dark -> flat -> colour -> undistort + register -> normtexture.

`process_frame` is a plain function of a file and a `Calibration`; it reads nothing
else and writes nothing, so a process pool or a Dask worker can run it anywhere and a
rerun gives the same numbers. The work is confined to the part of the frame the sample
covers: the whole mosaic is read, but only the holder's window is dark-cleaned and
demosaiced, and the resampling touches each texel once.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from .calibration import Calibration
from .dark import MasterDark, entropy_dark_scale, repair_hot_pixels
from .errors import ProcessingError
from .holder_fit import HolderLayout, fit_holder
from .raw import Mosaic, demosaic, read_mosaic
from .registration import (
    HolderMarkers,
    detect_markers,
    homography_from_markers,
    homography_from_pose,
    marker_centre,
    normtexture_maps,
    pose_from_kinematics,
    resample,
    tileable,
    view_obliquity_deg,
)

# Beyond this obliquity marker centres are too foreshortened to beat the pose.
MAX_MARKER_OBLIQUITY_DEG = 50.0
_DETECT_MAX_WIDTH = 2000  # wider frames are binned 2×2 for the marker search
# A holder fit whose residual exceeds this share of the ink-to-plate contrast, or that
# moves the plate's corners further than this, is not trusted (the start is kept).
MAX_FIT_RESIDUAL = 0.2
MAX_FIT_SHIFT_MM = 3.0


@dataclass
class FrameResult:
    """A processed frame: the normtexture, its tileable crop, and what was done."""

    normtexture: np.ndarray  # (size, size, 3) float32: BTF in 1/sr, linear sRGB
    tile: np.ndarray  # (256, 256, 3) float32
    homography: np.ndarray  # sample mm -> undistorted pixels
    info: dict = field(default_factory=dict)


def _green_preview(m: Mosaic, *, binned: bool) -> tuple[np.ndarray, float, float]:
    """An 8-bit grey image for marker search, its scale and offset to full-frame pixels."""
    d = m.data
    if binned:
        gpos = [(r, c) for r in range(2) for c in range(2) if m.pattern[r, c] == 1]
        h2, w2 = d.shape[0] // 2 * 2, d.shape[1] // 2 * 2
        g = sum(d[r:h2:2, c:w2:2] for r, c in gpos) / len(gpos)
        scale, offset = 2.0, 0.5
    else:
        g = demosaic(d, m.pattern)[..., 1]
        scale, offset = 1.0, 0.0
    top = float(np.percentile(g[::4, ::4], 99.5)) or 1.0
    g8 = (np.sqrt(np.clip(g / top, 0, 1)) * 255 + 0.5).astype(np.uint8)
    return g8, scale, offset


def find_markers(m: Mosaic, markers: HolderMarkers, *, cleaned: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """Marker corners (full-frame pixels), searched on a binned preview, refined at full resolution."""
    data = m.data if cleaned is None else cleaned
    binned = m.data.shape[1] > _DETECT_MAX_WIDTH
    g8, scale, offset = _green_preview(Mosaic(data, m.pattern, m.white_dn, m.path), binned=binned)
    coarse = detect_markers(g8, markers)
    if not binned:
        return coarse
    found: dict[int, np.ndarray] = {}
    h, w = data.shape
    for mid, c in coarse.items():
        c = c * scale + offset
        lo, hi = c.min(axis=0), c.max(axis=0)
        pad = (hi - lo).max() * 0.6 + 8
        x0, y0 = int(max(lo[0] - pad, 0)) // 2 * 2, int(max(lo[1] - pad, 0)) // 2 * 2
        x1, y1 = int(min(hi[0] + pad, w)), int(min(hi[1] + pad, h))
        g = demosaic(data, m.pattern, rows=slice(y0, y1), cols=slice(x0, x1))[..., 1]
        top = float(np.percentile(g, 99.5)) or 1.0
        crop8 = (np.sqrt(np.clip(g / top, 0, 1)) * 255 + 0.5).astype(np.uint8)
        fine = detect_markers(crop8, markers).get(mid)
        found[mid] = fine + (x0, y0) if fine is not None else c
    return found


def _holder_image(m: Mosaic, h: np.ndarray, geo, layout: HolderLayout) -> tuple[np.ndarray, float, float, tuple[int, int]]:
    """The green image of the window the holder covers (binned 2×2 on wide frames): image, scale, offset, window origin."""
    hw, hh = layout.holder_mm[0] / 2 + 3, layout.holder_mm[1] / 2 + 3
    outline = np.array([[x, y, 1.0] for x in np.linspace(-hw, hw, 9) for y in (-hh, hh)] +
                       [[x, y, 1.0] for y in np.linspace(-hh, hh, 9) for x in (-hw, hw)]).T
    q = h @ outline
    und = (q[:2] / q[2]).T
    px, _ = cv2.projectPoints(np.column_stack([und, np.ones(len(und))]) @ np.linalg.inv(geo.camera_matrix).T,
                              np.zeros(3), np.zeros(3), geo.camera_matrix, geo.dist_coeffs)
    px = px.reshape(-1, 2)
    hgt, wid = m.data.shape
    x0 = int(max(math.floor(px[:, 0].min()) - 8, 0)) // 2 * 2
    y0 = int(max(math.floor(px[:, 1].min()) - 8, 0)) // 2 * 2
    x1 = int(min(math.ceil(px[:, 0].max()) + 8, wid)) // 2 * 2
    y1 = int(min(math.ceil(px[:, 1].max()) + 8, hgt)) // 2 * 2
    if x1 - x0 < 8 or y1 - y0 < 8:
        return np.zeros((0, 0), np.float32), 1.0, 0.0, (0, 0)
    if wid > _DETECT_MAX_WIDTH:
        # Binned green: the mean of a 2×2 block's two green photosites, no interpolation.
        d = m.data[y0:y1, x0:x1]
        gpos = [(r, c) for r in range(2) for c in range(2) if m.pattern[r, c] == 1]
        g = sum(d[r::2, c::2] for r, c in gpos) / np.float32(len(gpos))
        return g, 2.0, 0.5, (x0, y0)
    g = demosaic(m.data, m.pattern, rows=slice(y0, y1), cols=slice(x0, x1))[..., 1]
    return g, 1.0, 0.0, (x0, y0)


def refine_with_holder(m: Mosaic, h: np.ndarray, geo, markers: HolderMarkers, sample_mm, info: dict) -> np.ndarray:
    """`h` refined by the holder fit (`holder_fit`), or `h` itself when the fit is not trusted; notes in `info`."""
    layout = HolderLayout.from_markers(markers, sample_mm)
    g, scale, offset, (x0, y0) = _holder_image(m, h, geo, layout)
    if g.size == 0:
        info["holder_fit"] = "holder outside the frame"
        return h
    # The window's pixel (i, j) is full-frame (scale·j + offset + x0, …): fold the window's origin into a shifted calibration.
    h_window = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]]) @ h
    fit = fit_holder(g, scale, offset, h_window, _shifted(geo, x0, y0), layout)
    info["holder_fit"] = {"residual": round(fit.residual, 4), "pixels": fit.pixels, "iterations": fit.iterations,
                          "shift_mm": round(fit.shift_mm, 4), "converged": fit.converged}
    if not (fit.converged and fit.residual <= MAX_FIT_RESIDUAL and fit.shift_mm <= MAX_FIT_SHIFT_MM):
        return h
    return _unshift(fit.homography, x0, y0)


def _shifted(geo, x0: float, y0: float):
    """The calibration as seen from a window whose top-left pixel is full-frame (x0, y0)."""
    import dataclasses

    k = geo.camera_matrix.copy()
    k[0, 2] -= x0
    k[1, 2] -= y0
    return dataclasses.replace(geo, camera_matrix=k)


def _unshift(h_window: np.ndarray, x0: float, y0: float) -> np.ndarray:
    return np.array([[1.0, 0, x0], [0, 1.0, y0], [0, 0, 1.0]]) @ h_window


def process_frame(
    path,
    calibration: Calibration,
    *,
    markers: HolderMarkers,
    sample_rotation_world: np.ndarray | None = None,
    exposure_s: float,
    dark: MasterDark | None = None,
    size: int = 1024,
    sample_mm: tuple[float, float] = (100.0, 100.0),
    tile_size: int = 256,
    max_marker_obliquity_deg: float = MAX_MARKER_OBLIQUITY_DEG,
    holder_fit: bool = True,
) -> FrameResult:
    """Process one RAW frame of the sample into a normtexture.

    Parameters
    ----------
    path : path-like
        The RAW file (never modified).
    calibration : Calibration
        Geometry (with the camera's pose in the rig frame), flat field + light, colour.
    markers : HolderMarkers, keyword-only
    sample_rotation_world : (3, 3) array, keyword-only
        The sample's rotation from the achieved joint angles (btfrig.planning.kinematics); used
        when the markers are hidden or too oblique.
    exposure_s : float, keyword-only
    dark : MasterDark, keyword-only
        The session's master dark; scaled per frame by its entropy-minimising K.
    size : int, keyword-only
        Normtexture side in texels.

    Returns
    -------
    FrameResult
        ``normtexture`` holds the BTF (radiance per unit irradiance on a plane facing
        the lamp, 1/sr) in linear sRGB, row 0 at the sample's +y edge.

    Raises
    ------
    NotARawError, ProcessingError
    """
    if not exposure_s or exposure_s <= 0:
        raise ProcessingError(f"{path}: exposure_s must be positive, got {exposure_s}")
    m = read_mosaic(path)
    info: dict = {"file": str(path)}
    geo = calibration.geometry
    if (m.data.shape[1], m.data.shape[0]) != (geo.width, geo.height):
        raise ProcessingError(f"{path}: frame is {m.data.shape[1]}×{m.data.shape[0]}, the geometric calibration "
                              f"{calibration.name} is for {geo.width}×{geo.height}")
    pattern = level = None
    k = 0.0
    if dark is not None:
        if dark.data.shape != m.data.shape:
            raise ProcessingError(f"{path}: the master dark is {dark.data.shape}, the frame {m.data.shape}")
        pattern, level = dark.pattern
        k = entropy_dark_scale(m.data, pattern)
    info["dark_k"] = round(k, 4)

    # Registration: markers where they are trustworthy, else the pose.
    found = find_markers(m, markers)
    info["markers_found"] = sorted(found)
    method, h = None, None
    if len(found) == len(markers.ids):
        centres = np.array([marker_centre(found[i]) for i in markers.ids])
        h = homography_from_markers(centres, markers.centres_mm, geo)
        obliquity = view_obliquity_deg(h, geo)
        info["obliquity_deg"] = round(obliquity, 2)
        if obliquity <= max_marker_obliquity_deg:
            method = "markers"
    if method is None:
        if sample_rotation_world is None:
            raise ProcessingError(f"{path}: {len(found)} of {len(markers.ids)} holder markers usable and no joint "
                                  "angles given for the pose fallback")
        r, t = pose_from_kinematics(geo, sample_rotation_world)
        h = homography_from_pose(geo, r, t)
        method = "pose"
        info["obliquity_deg"] = round(view_obliquity_deg(h, geo), 2)
    if holder_fit and markers.holder_mm is not None:
        refined = refine_with_holder(m, h, geo, markers, sample_mm, info)
        if refined is not h:
            h, method = refined, f"{method}+fit"
    info["registration"] = method
    info["homography"] = np.round(h, 9).tolist()

    map_x, map_y = normtexture_maps(h, geo, size=size, sample_mm=sample_mm)
    hgt, wid = m.data.shape
    margin = 8
    x0 = int(max(math.floor(float(map_x.min())) - margin, 0)) // 2 * 2
    y0 = int(max(math.floor(float(map_y.min())) - margin, 0)) // 2 * 2
    x1 = int(min(math.ceil(float(map_x.max())) + margin, wid))
    y1 = int(min(math.ceil(float(map_y.max())) + margin, hgt))
    if x1 - x0 < 4 or y1 - y0 < 4:
        raise ProcessingError(f"{path}: the sample is outside the frame ({method} registration)")
    window = m.data[y0:y1, x0:x1]
    if pattern is not None:
        window = window - np.float32(k) * (pattern[y0:y1, x0:x1] + np.float32(level))
        window = repair_hot_pixels(window, dark.hot[y0:y1, x0:x1])
    rgb = demosaic(window, m.pattern)
    # Flat field and light: the gain at every texel's source pixel (smooth: a coarse grid suffices).
    coarse = 33
    cy = cv2.resize(map_y, (coarse, coarse), interpolation=cv2.INTER_AREA)
    cx = cv2.resize(map_x, (coarse, coarse), interpolation=cv2.INTER_AREA)
    gain = cv2.resize(calibration.flat.gain(cx, cy), (size, size), interpolation=cv2.INTER_LINEAR)
    info["clipped_fraction"] = round(float(np.mean(rgb >= 0.98 * m.white_dn)), 6)
    del m, window  # the full mosaic is not needed any more
    tex = resample(rgb, map_x, map_y, origin=(x0, y0), overwrite=True)
    del rgb
    scale = 1.0 / (exposure_s * calibration.light_intensity * math.pi)  # DN -> π·BTF/π per channel
    tex /= gain
    tex *= scale.astype(np.float32)
    tex = cv2.transform(tex, calibration.colour.matrix.T.astype(np.float32))
    return FrameResult(tex, tileable(tex, out=tile_size), h, info)
