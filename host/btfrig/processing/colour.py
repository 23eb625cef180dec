"""Colour calibration: a ColorChecker Classic gives a matrix from camera RGB to linear sRGB.

The chart is found by OpenCV's `mcc` module (opencv-contrib; it needs an 8-bit image,
so it looks at a gamma-encoded preview), but the patch colours are measured on the
linear data: the mean of the central half of each patch. A 3×3 colour-correction
matrix from the measured patches to the chart's reference colours is fitted with
OpenCV's `ccm` module (minimising CIEDE2000), and each patch's remaining error is
reported as ΔE2000, computed by colour-science (G. Sharma, W. Wu and E. N. Dalal, "The
CIEDE2000 color-difference formula", Color Research & Application 30(1), 2005).

The API of `mcc` and `ccm` changed between OpenCV 4.x and 5.x; this module is written
for the 5.1 API, and pyproject.toml pins opencv-contrib-python-headless to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .errors import CalibrationRefused

PATCHES = 24


def srgb_preview(linear: np.ndarray, *, white: np.ndarray | float = 1.0) -> np.ndarray:
    """An 8-bit, sRGB-encoded preview (BGR, for OpenCV) of linear data divided by `white`."""
    x = np.clip(np.asarray(linear, np.float32) / np.asarray(white, np.float32), 0.0, 1.0)
    enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return cv2.cvtColor((enc * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2BGR)


def find_colorchecker(preview_bgr: np.ndarray) -> np.ndarray:
    """Corners of the 24 patches, (24, 4, 2) pixels, in the chart's reference order.

    Raises
    ------
    CalibrationRefused
        No ColorChecker found in the preview.
    """
    if preview_bgr.dtype != np.uint8:
        raise CalibrationRefused(f"find_colorchecker needs an 8-bit image, got {preview_bgr.dtype}")
    detector = cv2.mcc.CCheckerDetector_create()
    detector.setColorChartType(cv2.mcc.MCC24)
    if not detector.process(preview_bgr, 1):
        raise CalibrationRefused("colour: no ColorChecker (24 patches) found in the frame")
    charts = np.asarray(detector.getBestColorChecker().getColorCharts(), np.float64)
    if charts.shape != (PATCHES * 4, 2):
        raise CalibrationRefused(f"colour: the detector returned {charts.shape[0] // 4} patches, expected {PATCHES}")
    return charts.reshape(PATCHES, 4, 2)


def patch_means(linear: np.ndarray, patches: np.ndarray, *, shrink: float = 0.5) -> np.ndarray:
    """Mean linear colour of each patch's central part: (n, 3).

    Parameters
    ----------
    linear : (H, W, 3) float array
    patches : (n, 4, 2) float array
        Patch corners in pixels.
    shrink : float, keyword-only
        Fraction of the patch (by side) averaged, about its centre: the edges mix in the
        card's black gaps through blur.
    """
    out = np.empty((len(patches), 3))
    for k, quad in enumerate(patches):
        centre = quad.mean(axis=0)
        poly = np.round((centre + shrink * (quad - centre)) * 16).astype(np.int32)
        mask = np.zeros(linear.shape[:2], np.uint8)
        cv2.fillConvexPoly(mask, poly, 1, lineType=cv2.LINE_8, shift=4)
        if not mask.any():
            raise CalibrationRefused(f"colour: patch {k + 1} is smaller than a pixel")
        out[k] = cv2.mean(linear, mask)[:3]
    return out


def reference_linear_srgb() -> np.ndarray:
    """The chart's reference colours as linear sRGB reflectances (24, 3), from OpenCV's `ccm` data."""
    model = cv2.ccm.ColorCorrectionModel(np.linspace(0.05, 0.9, PATCHES * 3).reshape(PATCHES, 1, 3), cv2.ccm.COLORCHECKER_MACBETH)
    model.setColorSpace(cv2.ccm.COLOR_SPACE_SRGB)
    model.setLinearization(cv2.ccm.LINEARIZATION_IDENTITY)
    model.compute()  # the reference is only exposed once a model is computed
    return np.asarray(model.getRefLinearRGB(), np.float64).reshape(PATCHES, 3)


def fit_colour_matrix(measured: np.ndarray) -> np.ndarray:
    """3×3 matrix M with ``linear_srgb = camera @ M`` fitted to the chart (OpenCV `ccm`, CIEDE2000 loss).

    `measured` is (24, 3) camera RGB per unit reflectance (white-card normalised), in
    the chart's patch order.
    """
    src = np.asarray(measured, np.float64).reshape(PATCHES, 1, 3)
    if not np.all(np.isfinite(src)) or np.any(src.max(axis=-1) <= 0):
        raise CalibrationRefused("colour: a patch measured no signal (is the chart lit?)")
    model = cv2.ccm.ColorCorrectionModel(src, cv2.ccm.COLORCHECKER_MACBETH)
    model.setColorSpace(cv2.ccm.COLOR_SPACE_SRGB)
    model.setCcmType(cv2.ccm.CCM_LINEAR)
    model.setLinearization(cv2.ccm.LINEARIZATION_IDENTITY)
    model.setDistance(cv2.ccm.DISTANCE_CIE2000)
    model.setInitialMethod(cv2.ccm.INITIAL_METHOD_LEAST_SQUARE)
    model.setSaturatedThreshold(0.0, 0.98)
    model.compute()
    return np.asarray(model.getColorCorrectionMatrix(), np.float64).reshape(3, 3)


def delta_e2000(linear_a: np.ndarray, linear_b: np.ndarray) -> np.ndarray:
    """CIEDE2000 between two sets of linear-sRGB colours (…, 3), via colour-science."""
    import colour

    def lab(rgb):
        xyz = colour.RGB_to_XYZ(np.asarray(rgb, float), colour.RGB_COLOURSPACES["sRGB"], apply_cctf_decoding=False)
        return colour.XYZ_to_Lab(xyz, colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]["D65"])

    return np.asarray(colour.delta_E(lab(linear_a), lab(linear_b), method="CIE 2000"), float)


@dataclass(frozen=True)
class ColourCalibration:
    """A colour matrix and its per-patch ΔE2000 against the chart's references."""

    matrix: np.ndarray  # (3, 3): linear_srgb = camera_per_reflectance @ matrix
    delta_e: np.ndarray  # (24,)

    def to_dict(self) -> dict:
        return {
            "matrix": self.matrix.tolist(),
            "delta_e2000": [round(float(v), 3) for v in self.delta_e],
            "delta_e2000_mean": round(float(np.mean(self.delta_e)), 3),
            "delta_e2000_max": round(float(np.max(self.delta_e)), 3),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ColourCalibration":
        return cls(np.asarray(d["matrix"], float), np.asarray(d["delta_e2000"], float))


def calibrate_colour(measured: np.ndarray, *, max_mean_delta_e: float = 3.0) -> ColourCalibration:
    """Fit the colour matrix and check it: refuse when the mean ΔE2000 exceeds `max_mean_delta_e`."""
    matrix = fit_colour_matrix(measured)
    de = delta_e2000(np.asarray(measured) @ matrix, reference_linear_srgb())
    if float(np.mean(de)) > max_mean_delta_e:
        raise CalibrationRefused(f"colour: mean ΔE2000 {np.mean(de):.2f} after correction exceeds {max_mean_delta_e} "
                                 f"(worst patch {int(np.argmax(de)) + 1}: {np.max(de):.2f}); check the lighting and the chart")
    return ColourCalibration(matrix, de)
