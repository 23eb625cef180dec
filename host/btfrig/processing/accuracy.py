"""Accuracy figures against a known truth: registration error in texels, texture PSNR.

Used by the tests and the accuracy report on the synthetic camera, whose DNGs come with
the exact pose and BTF; on a real rig the same functions compare against a reference.
"""

from __future__ import annotations

import cv2
import numpy as np

from .registration import texels_of_pixels


def registration_error_texels(true_pixels: np.ndarray, sample_points_mm: np.ndarray, homography: np.ndarray,
                              calibration, *, size: int = 1024, sample_mm: tuple[float, float] = (100.0, 100.0)) -> np.ndarray:
    """Distance (texels) between where the registration puts sample points and where they belong.

    `true_pixels` (N, 2) are the points' true positions in the camera image (from the
    simulator's projection); `sample_points_mm` (N, 2) their sample-frame coordinates.
    """
    got = texels_of_pixels(true_pixels, homography, calibration, size=size, sample_mm=sample_mm)
    w, h = sample_mm
    pts = np.asarray(sample_points_mm, float)
    want = np.column_stack([(pts[:, 0] + w / 2) / w * size - 0.5, (h / 2 - pts[:, 1]) / h * size - 0.5])
    return np.hypot(*(got - want).T)


def texture_psnr(texture: np.ndarray, truth: np.ndarray, *, compare_size: int = 256, border: float = 0.05) -> float:
    """PSNR (dB) of a texture against the truth, both box-averaged to `compare_size`².

    The averaging compares at a resolution the camera resolves (a 1024² normtexture of
    a 100 mm sample has 0.1 mm texels; a pixel of the camera covers 0.06 to 0.23 mm);
    the peak is the truth's maximum. A `border` (fraction of the side) is left out:
    at grazing views one pixel spans many texels across the view, so the lens blur
    mixes the white holder into the sample's outermost texels.
    """
    n = texture.shape[0]
    b = int(round(border * n))
    if b:
        texture, truth = texture[b:n - b, b:n - b], truth[b:n - b, b:n - b]
    a = cv2.resize(np.asarray(texture, np.float32), (compare_size, compare_size), interpolation=cv2.INTER_AREA)
    b = cv2.resize(np.asarray(truth, np.float32), (compare_size, compare_size), interpolation=cv2.INTER_AREA)
    mse = float(np.mean((a - b) ** 2))
    return float(10 * np.log10(float(b.max()) ** 2 / max(mse, 1e-30)))
