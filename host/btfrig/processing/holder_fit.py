"""Refining a homography by fitting the holder's known appearance to the frame.

Marker centres and the pose from the joint angles both place the holder to a few tenths
of a texel at best; at oblique views a texel across the view is a ninth of a pixel, so
that is not enough. But the holder itself is known exactly: a white plate of
`sample.holder_mm` with four ArUco markers whose every cell is known from the
dictionary, in front of a dark background. So the frame is compared with a model of it
and the homography adjusted until they agree (a Lucas–Kanade / Gauss–Newton fit, with
the grey levels of ink, plate and background fitted alongside, so the light's strength
and direction do not matter).

The model of what a pixel records is the holder's reflectance (ink, plate, background
as coverage fractions, exact for the axis-aligned cells) blurred by the pixel's
footprint and the lens: a Gaussian of variance `pixel²/12 + optical_blur_px²` in
image pixels, carried into the holder's plane through the homography's local
Jacobian at each corner region (so at oblique views the blur is long across the view).
Every pixel of the four corner regions (the markers and the plate around them) takes
part, so no single edge or corner decides, and the blur's symmetry leaves every edge
where it is: no inward pull as ArUco's corners have. The plate's own outline is left
out by default (what lies behind it differs from rig to rig); `outer_margin_mm` > 0
takes it in, against a uniform background.

The sample itself (unknown texture, and a pile that may overhang its edge at grazing
views) is kept out: the regions start `sample_margin_mm` outside the sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .registration import HolderMarkers


@dataclass(frozen=True)
class HolderLayout:
    """What the fit knows about the holder: plate and sample sizes, markers and their cells."""

    markers: HolderMarkers
    holder_mm: tuple[float, float]
    sample_mm: tuple[float, float]
    cells: dict  # marker id -> (n, n) bool, True where the marker is black (border included)

    @classmethod
    def from_markers(cls, markers: HolderMarkers, sample_mm: tuple[float, float]) -> "HolderLayout":
        if markers.holder_mm is None:
            raise ValueError("holder fit: the markers carry no holder size (HolderMarkers.from_rig gives it)")
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, markers.dictionary))
        n = dictionary.markerSize + 2
        cells = {}
        for mid in markers.ids:
            img = cv2.aruco.generateImageMarker(dictionary, mid, n * 8, borderBits=1)
            cells[mid] = img[4::8, 4::8] < 128
        return cls(markers, tuple(float(v) for v in markers.holder_mm), tuple(float(v) for v in sample_mm), cells)


def _coverage_1d(edges: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Fraction of each raster cell [edges[i], edges[i+1]] inside [lo, hi]."""
    a, b = edges[:-1], edges[1:]
    return np.clip((np.minimum(b, hi) - np.maximum(a, lo)) / (b - a), 0.0, 1.0)


@dataclass
class _Region:
    """One corner of the holder: the rasters of ink and background coverage, blurred."""

    x0: float  # raster cell (0, 0) starts at (x0, y0) mm; rows go towards +y
    y0: float
    res: float
    stacks: tuple  # (ink, d ink/dx, d ink/dy) and (bg, d bg/dx, d bg/dy) as 3-channel rasters
    bounds: tuple  # (xmin, xmax, ymin, ymax) mm: where pixels are taken

    def sample(self, x: np.ndarray, y: np.ndarray) -> list[np.ndarray]:
        """ink, bg, d ink/dx, d ink/dy, d bg/dx, d bg/dy at the points (bilinear)."""
        cx = ((x - self.x0) / self.res - 0.5).astype(np.float32).reshape(-1, 1)
        cy = ((y - self.y0) / self.res - 0.5).astype(np.float32).reshape(-1, 1)
        ink = cv2.remap(self.stacks[0], cx, cy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
        bg = cv2.remap(self.stacks[1], cx, cy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
        return [ink[:, 0], bg[:, 0], ink[:, 1], ink[:, 2], bg[:, 1], bg[:, 2]]


def _gaussian_kernel(cov: np.ndarray, res: float) -> np.ndarray:
    sd = math.sqrt(float(np.max(np.linalg.eigvalsh(cov))))
    r = max(1, int(math.ceil(3.5 * sd / res)))
    g = np.arange(-r, r + 1) * res
    xx, yy = np.meshgrid(g, g)
    inv = np.linalg.inv(cov)
    k = np.exp(-0.5 * (inv[0, 0] * xx * xx + 2 * inv[0, 1] * xx * yy + inv[1, 1] * yy * yy))
    return (k / k.sum()).astype(np.float32)


def _region(layout: HolderLayout, sx: int, sy: int, cov_mm: np.ndarray, *, sample_margin_mm: float,
            outer_margin_mm: float) -> _Region:
    """The corner region at signs (sx, sy) with its rasters blurred by `cov_mm` (mm²)."""
    hw, hh = layout.holder_mm[0] / 2, layout.holder_mm[1] / 2
    sw, sh = layout.sample_mm[0] / 2, layout.sample_mm[1] / 2
    # Pixels are taken between the sample's edge (plus a margin) and just past the plate's edge.
    ax = sorted((sx * (sw + sample_margin_mm), sx * (hw + outer_margin_mm)))
    ay = sorted((sy * (sh + sample_margin_mm), sy * (hh + outer_margin_mm)))
    sd_min = math.sqrt(float(np.min(np.linalg.eigvalsh(cov_mm))))
    sd_max = math.sqrt(float(np.max(np.linalg.eigvalsh(cov_mm))))
    res = float(np.clip(sd_min / 2, 0.025, 0.1))
    pad = 4 * sd_max + 1.0
    nx = int(math.ceil((ax[1] - ax[0] + 2 * pad) / res))
    ny = int(math.ceil((ay[1] - ay[0] + 2 * pad) / res))
    x0, y0 = ax[0] - pad, ay[0] - pad
    ex, ey = x0 + np.arange(nx + 1) * res, y0 + np.arange(ny + 1) * res
    holder = np.outer(_coverage_1d(ey, -hh, hh), _coverage_1d(ex, -hw, hw))
    ink = np.zeros((ny, nx))
    m = layout.markers
    for mid, (cx, cy) in zip(m.ids, m.centres_mm):
        if np.sign(cx) != sx or np.sign(cy) != sy:
            continue
        cells = layout.cells[mid]
        n = cells.shape[0]
        step = m.size_mm / n
        left, top = cx - m.size_mm / 2, cy + m.size_mm / 2
        # Coverage of raster rows by each cell row, of raster columns by each cell column:
        # the ink raster is their product through the cell pattern (exact for square cells).
        rows = np.column_stack([_coverage_1d(ey, top - (r + 1) * step, top - r * step) for r in range(n)])
        cols = np.column_stack([_coverage_1d(ex, left + c * step, left + (c + 1) * step) for c in range(n)])
        ink += rows @ cells.astype(float) @ cols.T
    bg = 1.0 - holder
    k = _gaussian_kernel(cov_mm, res)
    ink_b = cv2.filter2D(ink.astype(np.float32), -1, k, borderType=cv2.BORDER_REPLICATE)
    bg_b = cv2.filter2D(bg.astype(np.float32), -1, k, borderType=cv2.BORDER_REPLICATE)
    del ink, bg, holder
    gi_y, gi_x = np.gradient(ink_b, np.float32(res))
    gb_y, gb_x = np.gradient(bg_b, np.float32(res))
    return _Region(x0, y0, res, (np.dstack([ink_b, gi_x, gi_y]), np.dstack([bg_b, gb_x, gb_y])),
                   (ax[0], ax[1], ay[0], ay[1]))


def _apply(h_inv: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = h_inv @ np.vstack([u.T, np.ones(len(u))])
    return q[0] / q[2], q[1] / q[2]


@dataclass
class FitResult:
    homography: np.ndarray  # sample mm -> undistorted pixels
    residual: float  # RMS residual relative to the plate-to-ink contrast
    pixels: int
    iterations: int
    shift_mm: float  # largest move of a region corner from the starting homography
    converged: bool


def fit_holder(image: np.ndarray, scale: float, offset: float, h0: np.ndarray, calibration, layout: HolderLayout, *,
               optical_blur_px: float = 0.5, sample_margin_mm: float = 1.0, outer_margin_mm: float = -1.0,
               max_iterations: int = 12) -> FitResult:
    """Refine `h0` (sample mm -> undistorted pixels) by fitting the holder model to `image`.

    Parameters
    ----------
    image : (h, w) float array
        A grey (green) image of the frame; pixel (i, j) of it is full-frame pixel
        ``(scale·j + offset, scale·i + offset)`` and integrates `scale`² photosites.
    h0 : (3, 3) array
        The starting homography (marker centres or the pose).
    calibration : GeometryCalibration
        Camera matrix and distortion (pixels are undistorted with it).
    optical_blur_px : float, keyword-only
        Gaussian sigma of the lens (full-frame pixels), beyond the pixel's own box.
    """
    k, dist = calibration.camera_matrix, calibration.dist_coeffs
    hw, hh = layout.holder_mm[0] / 2 + outer_margin_mm, layout.holder_mm[1] / 2 + outer_margin_mm
    var_px = scale * scale / 12.0 + optical_blur_px ** 2
    h_inv0 = np.linalg.inv(h0)
    norm = max(hw, hh)
    nmat, nmat_inv = np.diag([1 / norm, 1 / norm, 1.0]), np.diag([norm, norm, 1.0])
    regions, pix = [], []
    ih, iw = image.shape
    for sx, sy in ((-1, 1), (1, 1), (1, -1), (-1, -1)):
        c = np.array([sx * (layout.sample_mm[0] / 2 + hw) / 2, sy * (layout.sample_mm[1] / 2 + hh) / 2, 1.0])
        # The local Jacobian d(pixel)/d(mm) at the region's centre carries the blur into mm.
        p0 = h0 @ c
        jac = np.empty((2, 2))
        for j, d in enumerate(np.eye(3)[:2]):
            p1 = h0 @ (c + 0.01 * d)
            jac[:, j] = (p1[:2] / p1[2] - p0[:2] / p0[2]) / 0.01
        jinv = np.linalg.inv(jac)
        cov_mm = jinv @ (var_px * np.eye(2)) @ jinv.T
        reg = _region(layout, sx, sy, cov_mm, sample_margin_mm=sample_margin_mm, outer_margin_mm=outer_margin_mm)
        xb0, xb1, yb0, yb1 = reg.bounds
        corners = np.array([[xb0, yb0, 1], [xb1, yb0, 1], [xb1, yb1, 1], [xb0, yb1, 1]], float)
        und = (h0 @ corners.T)
        und = (und[:2] / und[2]).T
        dpx, _ = cv2.projectPoints(np.column_stack([und, np.ones(4)]) @ np.linalg.inv(k).T, np.zeros(3), np.zeros(3), k, dist)
        dpx = dpx.reshape(-1, 2)
        lo = np.floor((dpx.min(axis=0) - offset) / scale).astype(int) - 1
        hi = np.ceil((dpx.max(axis=0) - offset) / scale).astype(int) + 2
        lo, hi = np.maximum(lo, 0), np.minimum(hi, (iw, ih))
        if np.any(hi - lo < 2):
            continue
        jj, ii = np.meshgrid(np.arange(lo[0], hi[0]), np.arange(lo[1], hi[1]))
        full = np.column_stack([jj.ravel() * scale + offset, ii.ravel() * scale + offset])
        u = cv2.undistortPoints(full.reshape(-1, 1, 2).astype(np.float64), k, dist, P=k).reshape(-1, 2)
        x, y = _apply(h_inv0, u)
        inside = (x >= xb0) & (x <= xb1) & (y >= yb0) & (y <= yb1)
        if inside.sum() < 16:
            continue
        regions.append(reg)
        pix.append((u[inside], np.asarray(image, np.float32)[ii.ravel()[inside], jj.ravel()[inside]].astype(np.float64)))
    n_pix = sum(len(p[1]) for p in pix)
    if len(regions) < 3:
        return FitResult(h0, float("inf"), n_pix, 0, 0.0, False)
    obs = np.concatenate([p[1] for p in pix])
    h_inv = h_inv0.copy()
    coef = None
    converged = False
    it = 0
    for it in range(1, max_iterations + 1):
        rows_t, rows_a = [], []
        for reg, (u, _) in zip(regions, pix):
            x, y = _apply(h_inv, u)
            ink, bg, gix, giy, gbx, gby = reg.sample(x, y)
            s, t = x / norm, y / norm
            rows_t.append((ink, bg, gix, giy, gbx, gby, s, t))
        ink = np.concatenate([r[0] for r in rows_t])
        bg = np.concatenate([r[1] for r in rows_t])
        if coef is None:
            basis = np.column_stack([np.ones_like(ink), ink, bg])
            coef = np.linalg.lstsq(basis, obs, rcond=1e-6)[0]
        gx = coef[1] * np.concatenate([r[2] for r in rows_t]) + coef[2] * np.concatenate([r[4] for r in rows_t])
        gy = coef[1] * np.concatenate([r[3] for r in rows_t]) + coef[2] * np.concatenate([r[5] for r in rows_t])
        s = np.concatenate([r[6] for r in rows_t])
        t = np.concatenate([r[7] for r in rows_t])
        # d(x, y)/d(homography parameters), in mm, for x' = N⁻¹ (I + D) N x.
        gxs, gyt = gx * norm, gy * norm
        a = np.column_stack([gxs * s, gxs * t, gxs, gyt * s, gyt * t, gyt,
                             -(gxs * s + gyt * t) * s, -(gxs * s + gyt * t) * t,
                             np.ones_like(ink), ink, bg])
        resid = obs - (coef[0] + coef[1] * ink + coef[2] * bg)
        # Columns scaled to unit norm (the background term is nearly absent when the
        # regions end inside the plate); lstsq drops what the pixels do not determine.
        norms = np.linalg.norm(a, axis=0)
        norms[norms == 0] = 1.0
        a /= norms
        ata = a.T @ a + 1e-10 * np.eye(a.shape[1])
        delta = np.linalg.solve(ata, a.T @ resid) / norms
        d = np.array([[delta[0], delta[1], delta[2]], [delta[3], delta[4], delta[5]], [delta[6], delta[7], 0.0]])
        h_inv = nmat_inv @ (np.eye(3) + d) @ nmat @ h_inv
        coef = coef + delta[8:]
        # Largest move of a plate corner this step, in mm.
        move = float(np.max(np.abs(d[:2, :2]).sum(axis=1) + np.abs(d[:2, 2]))) * norm
        if move < 1e-4:
            converged = True
            break
    x_all, y_all = [], []
    for reg, (u, _) in zip(regions, pix):
        x, y = _apply(h_inv, u)
        ink, bg = reg.sample(x, y)[:2]
        x_all.append(ink), y_all.append(bg)
    ink, bg = np.concatenate(x_all), np.concatenate(y_all)
    resid = obs - (coef[0] + coef[1] * ink + coef[2] * bg)
    contrast = abs(coef[1]) or 1.0
    h = np.linalg.inv(h_inv)
    h /= h[2, 2]
    plate = np.array([[-hw, hh, 1], [hw, hh, 1], [hw, -hh, 1], [-hw, -hh, 1]], float).T
    moved = h_inv0 @ (h @ plate)
    shift = float(np.max(np.hypot(*(moved[:2] / moved[2] - plate[:2]))))
    return FitResult(h, float(np.sqrt(np.mean(resid ** 2)) / contrast), n_pix, it, shift, converged)
