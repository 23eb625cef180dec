"""Geometric calibration: intrinsics and lens distortion from ChArUco views; undistortion.

ChArUco boards (a chessboard whose white squares carry ArUco markers; S. Garrido-Jurado
et al., "Automatic generation and detection of highly reliable fiducial markers under
occlusion", Pattern Recognition 47(6), 2014) give chessboard saddle corners, which
locate to a small fraction of a pixel, each with an identity, so partial views count.
`cv2.calibrateCamera` fits Zhang's model (Z. Zhang, "A flexible new technique for camera
calibration", IEEE TPAMI 22(11), 2000) with OpenCV's five Brown–Conrady distortion
coefficients. A calibration is refused when its RMS reprojection error is large (bad
detections, a moving board, a refocused lens) or its views do not cover the frame
(distortion is only known where corners were seen).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from .errors import CalibrationRefused


@dataclass(frozen=True)
class CharucoBoardSpec:
    """The printed calibration board: squares across × down, square and marker sides, dictionary."""

    squares: tuple[int, int] = (9, 6)
    square_mm: float = 25.0
    marker_mm: float = 18.0
    dictionary: str = "DICT_5X5_100"

    def board(self):
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard(self.squares, self.square_mm / 1000, self.marker_mm / 1000, d)


@dataclass
class GeometryCalibration:
    """Intrinsics (OpenCV convention) with their quality figures."""

    camera_matrix: np.ndarray
    dist_coeffs: np.ndarray
    width: int
    height: int
    rms_px: float
    views: int
    coverage: float  # fraction of a 6 × 4 grid of image cells that saw a corner
    per_view_rms_px: list[float] = field(default_factory=list)
    # The camera's pose in the rig's world frame (world -> camera), when measured.
    world_to_camera_rvec: np.ndarray | None = None
    world_to_camera_tvec: np.ndarray | None = None
    # One standard deviation of (cx, cy) from the fit's covariance: with a long lens the
    # principal point is the least determined intrinsic (docs/processing.md, "Geometry").
    principal_point_sd_px: tuple[float, float] | None = None

    def to_dict(self) -> dict:
        out = {
            "camera_matrix": np.asarray(self.camera_matrix).tolist(),
            "dist_coeffs": np.asarray(self.dist_coeffs).ravel().tolist(),
            "width": self.width,
            "height": self.height,
            "rms_px": round(self.rms_px, 5),
            "views": self.views,
            "coverage": round(self.coverage, 4),
            "per_view_rms_px": [round(v, 5) for v in self.per_view_rms_px],
        }
        if self.principal_point_sd_px is not None:
            out["principal_point_sd_px"] = [round(float(v), 4) for v in self.principal_point_sd_px]
        if self.world_to_camera_rvec is not None:
            out["world_to_camera"] = {"rvec": np.asarray(self.world_to_camera_rvec).ravel().tolist(),
                                      "tvec_m": np.asarray(self.world_to_camera_tvec).ravel().tolist()}
        return out

    @classmethod
    def from_dict(cls, d: dict) -> "GeometryCalibration":
        pose = d.get("world_to_camera") or {}
        return cls(np.asarray(d["camera_matrix"], float), np.asarray(d["dist_coeffs"], float), int(d["width"]),
                   int(d["height"]), float(d["rms_px"]), int(d["views"]), float(d["coverage"]),
                   list(d.get("per_view_rms_px", [])),
                   np.asarray(pose["rvec"], float) if pose else None, np.asarray(pose["tvec_m"], float) if pose else None,
                   tuple(float(v) for v in d["principal_point_sd_px"]) if d.get("principal_point_sd_px") else None)


def detect_charuco(gray: np.ndarray, spec: CharucoBoardSpec = CharucoBoardSpec()) -> tuple[np.ndarray, np.ndarray]:
    """ChArUco corners (N, 2) and their ids (N,) in an 8-bit grey image; empty when none."""
    detector = cv2.aruco.CharucoDetector(spec.board())
    corners, ids, _, _ = detector.detectBoard(gray)
    if corners is None or ids is None or len(ids) == 0:
        return np.zeros((0, 2), np.float32), np.zeros(0, np.int32)
    return np.asarray(corners, np.float32).reshape(-1, 2), np.asarray(ids, np.int32).ravel()


def _coverage(points: list[np.ndarray], width: int, height: int, cells=(6, 4)) -> float:
    seen = np.zeros(cells[::-1], bool)
    for p in points:
        cx = np.clip((p[:, 0] / width * cells[0]).astype(int), 0, cells[0] - 1)
        cy = np.clip((p[:, 1] / height * cells[1]).astype(int), 0, cells[1] - 1)
        seen[cy, cx] = True
    return float(seen.mean())


def calibrate_geometry(
    views: list[tuple[np.ndarray, np.ndarray]],
    image_size: tuple[int, int],
    *,
    spec: CharucoBoardSpec = CharucoBoardSpec(),
    min_views: int = 6,
    min_corners: int = 12,
    max_rms_px: float = 0.5,
    min_coverage: float = 0.5,
) -> GeometryCalibration:
    """Calibrate from detected ChArUco views; refuse a poor result with the reason.

    Parameters
    ----------
    views : list of (corners (N, 2), ids (N,))
        From `detect_charuco`, one entry per frame.
    image_size : (width, height)
    spec : CharucoBoardSpec, keyword-only
    min_views : int, keyword-only
        Views with at least `min_corners` corners needed.
    max_rms_px : float, keyword-only
        Largest RMS reprojection error accepted.
    min_coverage : float, keyword-only
        Smallest fraction of a 6 × 4 grid of image cells that must have seen corners.

    Raises
    ------
    CalibrationRefused
    """
    board = spec.board()
    obj_pts, img_pts = [], []
    for corners, ids in views:
        if len(ids) < min_corners:
            continue
        o, i = board.matchImagePoints(corners.reshape(-1, 1, 2), ids.reshape(-1, 1))
        obj_pts.append(np.asarray(o, np.float32).reshape(-1, 3))
        img_pts.append(np.asarray(i, np.float32).reshape(-1, 2))
    if len(obj_pts) < min_views:
        raise CalibrationRefused(f"geometry: {len(obj_pts)} usable ChArUco views (≥ {min_corners} corners each); "
                                 f"at least {min_views} are needed: show the board in more poses")
    w, h = image_size
    coverage = _coverage(img_pts, w, h)
    if coverage < min_coverage:
        raise CalibrationRefused(f"geometry: the views cover {coverage:.0%} of the frame (at least {min_coverage:.0%} needed); "
                                 "move the board towards the corners")
    # k3 is left at zero: over the small field of a long lens it is not determined and
    # wanders to large values that only fit the noise.
    # Tangential distortion is fitted: fixing it at zero narrows the principal point's
    # spread fivefold but moves it by the lens's decentring (1.2-1.6 px on the simulator's).
    rms, k, d, rvecs, tvecs, sd_intrinsics, _, _ = cv2.calibrateCameraExtended(
        obj_pts, img_pts, (w, h), None, None, flags=cv2.CALIB_FIX_K3)[:8]
    sd = np.asarray(sd_intrinsics, float).ravel()  # fx, fy, cx, cy, k1, k2, p1, p2, k3, ...
    per_view = []
    for o, i, r, t in zip(obj_pts, img_pts, rvecs, tvecs):
        proj, _ = cv2.projectPoints(o, r, t, k, d)
        per_view.append(float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - i) ** 2, axis=1)))))
    if rms > max_rms_px:
        worst = int(np.argmax(per_view))
        raise CalibrationRefused(f"geometry: RMS reprojection error {rms:.3f} px exceeds {max_rms_px} px "
                                 f"(worst view {worst}: {per_view[worst]:.3f} px); retake blurred or moved views")
    return GeometryCalibration(k, d.ravel(), w, h, float(rms), len(obj_pts), coverage, per_view,
                               principal_point_sd_px=(float(sd[2]), float(sd[3])))


def undistort(image: np.ndarray, calibration: GeometryCalibration) -> np.ndarray:
    """The image as a distortion-free pinhole with the same camera matrix would see it."""
    return cv2.undistort(image, calibration.camera_matrix, calibration.dist_coeffs)
