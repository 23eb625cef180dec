"""Registration: from a camera frame to a normtexture of the sample seen from the front.

The sample holder carries four ArUco markers at its corners (ids clockwise from the
top-left, midway between the sample's edge and the holder's; the rig file's
`sample.markers`). Their centres locate the holder plane: a homography maps the
frontal plane (θ = 0) onto the (undistorted) image, and the sample is resampled onto a
square grid of texels, the normtexture (1024 × 1024 by default, thesis §5.3.4). Lens
undistortion and rectification happen in one resampling: every texel's position is
carried through the homography and then the lens model, so the image is interpolated
once.

Marker centres, not corners: ArUco's corner refinement pulls the outer corners of a
blurred black square inwards by about half a pixel, the same at every corner, so the
intersection of the diagonals stays where the centre is.

When markers are hidden or seen too obliquely to trust, the homography comes from the
pose instead: the sample's rotation from the achieved joint angles (btfrig.planning.kinematics)
and the camera's pose in the rig's frame from the geometric calibration.

Texel convention (as the Bonn BTF database and btfrig's ground truth): row 0 is the
sample's +y edge, column 0 its −x edge; texel (u, v) covers the square of side
``size_mm / size`` whose centre is ``x = −W/2 + (u + ½)·W/size, y = H/2 − (v + ½)·H/size``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from .errors import ProcessingError


@dataclass(frozen=True)
class HolderMarkers:
    """The holder's four markers: ids (clockwise from top-left), side and centres in the sample frame (mm)."""

    ids: tuple[int, ...]
    size_mm: float
    centres_mm: np.ndarray  # (4, 2)
    dictionary: str
    holder_mm: tuple[float, float] | None = None  # the plate they sit on (for the holder fit)

    @classmethod
    def from_rig(cls, rig) -> "HolderMarkers":
        s = rig.sample
        cx = (s.size_mm[0] / 2 + s.holder_mm[0] / 2) / 2
        cy = (s.size_mm[1] / 2 + s.holder_mm[1] / 2) / 2
        centres = np.array([(-cx, cy), (cx, cy), (cx, -cy), (-cx, -cy)], float)
        return cls(tuple(s.markers.ids), float(s.markers.size_mm), centres, s.markers.dictionary,
                   (float(s.holder_mm[0]), float(s.holder_mm[1])))


def detect_markers(gray: np.ndarray, markers: HolderMarkers) -> dict[int, np.ndarray]:
    """The holder's markers found in an 8-bit grey image: id -> (4, 2) corners (ArUco order)."""
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, markers.dictionary))
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    corners, ids, _ = cv2.aruco.ArucoDetector(dictionary, params).detectMarkers(gray)
    found: dict[int, np.ndarray] = {}
    if ids is None:
        return found
    for c, i in zip(corners, ids.ravel()):
        if int(i) in markers.ids and int(i) not in found:
            found[int(i)] = np.asarray(c, np.float64).reshape(4, 2)
    return found


def marker_centre(corners: np.ndarray) -> np.ndarray:
    """Intersection of the diagonals of a quadrilateral (4, 2): the projected centre of a square."""
    p0, p1, p2, p3 = np.asarray(corners, float)
    d1, d2 = p2 - p0, p3 - p1
    a = np.array([d1, -d2]).T
    s, _ = np.linalg.solve(a, p1 - p0)
    return p0 + s * d1


def texel_to_sample_mm(size: int, sample_mm: tuple[float, float]) -> np.ndarray:
    """3×3 affine taking texel coordinates (u, v, 1) to sample-frame millimetres (x, y, 1)."""
    w, h = sample_mm
    return np.array([[w / size, 0.0, -w / 2 + 0.5 * w / size],
                     [0.0, -h / size, h / 2 - 0.5 * h / size],
                     [0.0, 0.0, 1.0]])


def homography_from_markers(centres_px: np.ndarray, centres_mm: np.ndarray, calibration) -> np.ndarray:
    """Homography sample-plane mm -> undistorted pixels from marker centres (distorted pixels)."""
    undist = cv2.undistortPoints(np.asarray(centres_px, np.float64).reshape(-1, 1, 2), calibration.camera_matrix,
                                 calibration.dist_coeffs, P=calibration.camera_matrix).reshape(-1, 2)
    h, _ = cv2.findHomography(np.asarray(centres_mm, np.float64), undist, 0)
    if h is None:
        raise ProcessingError("registration: the marker centres are degenerate (collinear)")
    return h


def homography_from_pose(calibration, sample_to_camera_rotation: np.ndarray, sample_to_camera_t_m: np.ndarray) -> np.ndarray:
    """Homography sample-plane mm -> undistorted pixels for a known pose (plane z = 0)."""
    r = np.asarray(sample_to_camera_rotation, float)
    t = np.asarray(sample_to_camera_t_m, float).ravel() * 1000.0
    return calibration.camera_matrix @ np.column_stack([r[:, 0], r[:, 1], t])


def pose_from_kinematics(calibration, sample_rotation_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) sample -> camera from the sample's rotation in the rig's world frame and the
    camera's calibrated pose in that frame (the sample's centre is the world origin)."""
    if calibration.world_to_camera_rvec is None:
        raise ProcessingError("registration: the geometric calibration has no camera pose in the rig frame; "
                              "rerun `btfrig calibrate geometry` (it shoots the holder at the home pose)")
    r_cw, _ = cv2.Rodrigues(np.asarray(calibration.world_to_camera_rvec, float))
    return r_cw @ np.asarray(sample_rotation_world, float), np.asarray(calibration.world_to_camera_tvec, float).ravel()


def view_obliquity_deg(h_mm_to_undist: np.ndarray, calibration) -> float:
    """The angle between the sample's normal and the camera's axis implied by a homography."""
    kinv = np.linalg.inv(calibration.camera_matrix)
    m = kinv @ h_mm_to_undist
    r1, r2 = m[:, 0] / np.linalg.norm(m[:, 0]), m[:, 1] / np.linalg.norm(m[:, 1])
    n = np.cross(r1, r2)
    return math.degrees(math.acos(min(1.0, abs(float(n[2])) / float(np.linalg.norm(n)))))


def normtexture_maps(h_mm_to_undist: np.ndarray, calibration, *, size: int = 1024,
                     sample_mm: tuple[float, float] = (100.0, 100.0), step: int = 8) -> tuple[np.ndarray, np.ndarray]:
    """Where each texel's centre lands in the (distorted) camera image: map_x, map_y (size, size) float32.

    The homography takes the texel to undistorted pixels, the lens model (OpenCV's, the
    calibration's coefficients) takes it on to where the camera recorded it. Both are
    smooth, so they are evaluated exactly on a grid every `step` texels and
    interpolated bilinearly in between (the difference is far below 0.001 px).
    """
    h = h_mm_to_undist @ texel_to_sample_mm(size, sample_mm)
    nodes = np.unique(np.append(np.arange(0, size, step), size - 1)).astype(np.float64)
    v, u = np.meshgrid(nodes, nodes, indexing="ij")
    q = h @ np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
    und = (q[:2] / q[2]).T
    kinv = np.linalg.inv(calibration.camera_matrix)
    norm = np.column_stack([und, np.ones(len(und))]) @ kinv.T
    dist, _ = cv2.projectPoints(norm, np.zeros(3), np.zeros(3), calibration.camera_matrix, calibration.dist_coeffs)
    coarse = dist.reshape(len(nodes), len(nodes), 2).astype(np.float32)
    # Fractional node index of every texel, then bilinear interpolation of the node grid.
    idx = np.interp(np.arange(size), nodes, np.arange(len(nodes))).astype(np.float32)
    gx, gy = np.meshgrid(idx, idx)
    fine = cv2.remap(coarse, gx, gy, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    return fine[..., 0].copy(), fine[..., 1].copy()


def texels_of_pixels(points_px: np.ndarray, h_mm_to_undist: np.ndarray, calibration, *, size: int = 1024,
                     sample_mm: tuple[float, float] = (100.0, 100.0)) -> np.ndarray:
    """Inverse of `normtexture_maps` at points: texel coordinates (N, 2) of distorted pixels."""
    undist = cv2.undistortPoints(np.asarray(points_px, np.float64).reshape(-1, 1, 2), calibration.camera_matrix,
                                 calibration.dist_coeffs, P=calibration.camera_matrix).reshape(-1, 2)
    h = np.linalg.inv(h_mm_to_undist @ texel_to_sample_mm(size, sample_mm))
    q = h @ np.column_stack([undist, np.ones(len(undist))]).T
    return (q[:2] / q[2]).T


def resample(image: np.ndarray, map_x: np.ndarray, map_y: np.ndarray, *, origin: tuple[int, int] = (0, 0),
             overwrite: bool = False) -> np.ndarray:
    """Bilinear resampling of `image` (a window whose top-left pixel is `origin` = (x, y)) at the maps.

    Where texels are larger than pixels (a distant or full-resolution view), the image
    is first low-passed by a Gaussian matched to the texel footprint, so the texture is
    averaged, not aliased. With `overwrite` the low-pass is done in `image`'s own memory
    (a 24 MP frame's window is some 70 MB).
    """
    ox, oy = origin
    mx, my = map_x - np.float32(ox), map_y - np.float32(oy)
    # Pixels per texel, from the map's spacing: the footprint to integrate over.
    sx = float(np.median(np.hypot(np.diff(mx, axis=1), np.diff(my, axis=1))))
    sy = float(np.median(np.hypot(np.diff(mx, axis=0), np.diff(my, axis=0))))
    footprint = max(sx, sy)
    src = image
    if footprint > 1.2:
        sigma = 0.5 * math.sqrt(footprint**2 - 1.0)
        src = cv2.GaussianBlur(image, (0, 0), sigmaX=sigma, borderType=cv2.BORDER_REPLICATE,
                               dst=image if overwrite else None)
    return cv2.remap(src, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def tileable(normtexture: np.ndarray, *, crop: float = 550 / 1024, out: int = 256, blend: float = 0.125) -> np.ndarray:
    """The thesis's final texture: a central square crop, resized, edges blended to tile.

    Parameters
    ----------
    normtexture : (N, N, C) array
    crop : float, keyword-only
        Side of the crop as a fraction of the normtexture (thesis: about 550 of 1024).
    out : int, keyword-only
        Side of the result (thesis: 256).
    blend : float, keyword-only
        Width of the blended band as a fraction of `out`.

    Notes
    -----
    Linear edge blending: the crop is taken `blend·out` texels larger than needed;
    over the first `b` rows (and columns) of the result the texture fades linearly from
    the texels just past the far edge to its own, so the last row continues into the
    first when tiled, and there is no seam.

    Examples
    --------
    >>> t = tileable(np.random.default_rng(0).random((1024, 1024, 3)).astype(np.float32))
    >>> t.shape
    (256, 256, 3)
    """
    n = normtexture.shape[0]
    b = max(1, int(round(blend * out)))
    side = out + b
    crop_px = int(round(crop * n * side / out))
    c0 = (n - crop_px) // 2
    region = normtexture[c0:c0 + crop_px, c0:c0 + crop_px]
    interp = cv2.INTER_AREA if crop_px > side else cv2.INTER_LINEAR
    big = cv2.resize(region, (side, side), interpolation=interp).astype(np.float32)
    if big.ndim == 2:
        big = big[..., None]
    w = (np.arange(b, dtype=np.float32) / b)[:, None]
    res = big[:, :out].copy()
    res[:, :b] = (1 - w.T[..., None]) * big[:, out:out + b] + w.T[..., None] * big[:, :b]
    res2 = res[:out].copy()
    res2[:b] = (1 - w[..., None]) * res[out:out + b] + w[..., None] * res[:b]
    return res2.reshape(out, out, *normtexture.shape[2:])
