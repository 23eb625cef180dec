"""Flat field and light intensity from white-card frames.

A white, matte card filling the view, lit like the sample, shows the camera's and the
lamp's spatial non-uniformity (lens fall-off, vignetting, an uneven beam) multiplied by
the lamp's intensity. Following the thesis (and Mitsunaga and Nayar, "Radiometric self
calibration", CVPR 1999, for the fitting of a smooth surface), the frame is reduced to
block means and a low-order 2-D polynomial is fitted: the fit is smooth, so the card's
texture and the sensor noise do not enter the correction. The fit's value at the image
centre, per colour channel, divided by the exposure, the card's albedo and the cosine of
the light's incidence on the card, is the light's intensity as the camera sees it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import CalibrationRefused


def _design(x: np.ndarray, y: np.ndarray, order: int) -> np.ndarray:
    cols = [x**i * y**j for i in range(order + 1) for j in range(order + 1 - i)]
    return np.stack(cols, axis=-1)


@dataclass(frozen=True)
class FlatField:
    """A smooth per-channel gain surface over the image, 1 at the image centre.

    Attributes
    ----------
    coefficients : (3, n) float
        Polynomial coefficients per channel, in coordinates normalised to [−1, 1].
    order : int
        Total degree of the polynomial.
    width, height : int
        The image size the fit belongs to.
    centre_dn : (3,) float
        The fitted white-card signal at the image centre (DN above black).
    rms_residual : float
        Relative RMS of the block means about the fit (texture + noise + misfit).
    """

    coefficients: np.ndarray
    order: int
    width: int
    height: int
    centre_dn: np.ndarray
    rms_residual: float

    def gain(self, x_px: np.ndarray, y_px: np.ndarray) -> np.ndarray:
        """Relative response (…, 3) at pixel coordinates (1 at the centre)."""
        x = (np.asarray(x_px, np.float64) - (self.width - 1) / 2) / ((self.width - 1) / 2)
        y = (np.asarray(y_px, np.float64) - (self.height - 1) / 2) / ((self.height - 1) / 2)
        return (_design(x, y, self.order) @ self.coefficients.T).astype(np.float32)

    def to_dict(self) -> dict:
        return {
            "order": self.order,
            "width": self.width,
            "height": self.height,
            "coefficients": np.asarray(self.coefficients).tolist(),
            "centre_dn": np.asarray(self.centre_dn).tolist(),
            "rms_residual": self.rms_residual,
        }

    @classmethod
    def from_dict(cls, d: dict) -> "FlatField":
        return cls(np.asarray(d["coefficients"], float), int(d["order"]), int(d["width"]), int(d["height"]),
                   np.asarray(d["centre_dn"], float), float(d["rms_residual"]))


def fit_flat_field(image: np.ndarray, *, order: int = 4, block_px: int = 16, white_dn: float | None = None,
                   max_rms: float = 0.05) -> FlatField:
    """Fit a smooth flat field to a white-card frame.

    Parameters
    ----------
    image : (H, W, 3) float array
        Linear camera RGB (DN above black) of a white card filling the view.
    order : int, keyword-only
        Total degree of the polynomial (2 is the thesis's biquadratic; 4 follows cos⁴).
    block_px : int, keyword-only
        Side of the blocks averaged before fitting.
    white_dn : float, keyword-only
        The sensor's largest value; blocks reaching 98 % of it are left out (clipped).
    max_rms : float, keyword-only
        Refuse the fit when the block means scatter about it by more than this (relative):
        the card does not fill the view, is creased, or is lit unevenly.

    Raises
    ------
    CalibrationRefused
        Too few usable blocks, or the scatter exceeds `max_rms`.

    Examples
    --------
    >>> yy, xx = np.mgrid[0:200, 0:300]
    >>> r2 = ((xx - 149.5) / 150) ** 2 + ((yy - 99.5) / 150) ** 2
    >>> card = (1000 * (1 - 0.2 * r2))[..., None] * np.array([0.5, 1.0, 0.7])
    >>> flat = fit_flat_field(card, order=2)
    >>> np.round(flat.centre_dn).tolist(), round(float(flat.gain(0, 0)[1]), 3)
    ([500.0, 1000.0, 700.0], 0.713)
    """
    img = np.asarray(image, np.float64)
    h, w = img.shape[:2]
    bh, bw = h // block_px, w // block_px
    if bh < order + 2 or bw < order + 2:
        raise CalibrationRefused(f"flat field: a {w}×{h} image is too small for order {order} with {block_px}-px blocks")
    blocks = img[: bh * block_px, : bw * block_px].reshape(bh, block_px, bw, block_px, 3)
    means = blocks.mean(axis=(1, 3))
    ok = np.ones((bh, bw), bool)
    if white_dn is not None:
        ok &= blocks.max(axis=(1, 3, 4)) < 0.98 * white_dn
    yc = (np.arange(bh) + 0.5) * block_px - 0.5
    xc = (np.arange(bw) + 0.5) * block_px - 0.5
    xg, yg = np.meshgrid((xc - (w - 1) / 2) / ((w - 1) / 2), (yc - (h - 1) / 2) / ((h - 1) / 2))
    a = _design(xg[ok], yg[ok], order)
    if a.shape[0] < 3 * a.shape[1]:
        raise CalibrationRefused(f"flat field: only {a.shape[0]} unclipped blocks; lower the exposure")
    coef, *_ = np.linalg.lstsq(a, means[ok], rcond=None)  # (n, 3)
    centre = _design(np.zeros(1), np.zeros(1), order)[0] @ coef
    if np.any(centre <= 0):
        raise CalibrationRefused(f"flat field: no signal at the image centre (fit {centre.round(2).tolist()} DN)")
    residual = means[ok] / (a @ coef) - 1.0
    rms = float(np.sqrt(np.mean(residual**2)))
    if rms > max_rms:
        raise CalibrationRefused(f"flat field: the card is not uniform enough ({rms:.1%} scatter about the fit, limit {max_rms:.0%})")
    return FlatField((coef / centre).T, order, w, h, centre, rms)


def light_intensity(flat: FlatField, *, exposure_s: float, albedo: float, cos_incidence: float) -> np.ndarray:
    """DN per second per unit reflectance, per channel, for light falling normally.

    A Lambertian card of `albedo`, lit at incidence cos θ = `cos_incidence`, gives
    ``intensity · albedo · cos θ · t`` DN at the image centre.
    """
    if not (exposure_s > 0 and albedo > 0 and cos_incidence > 0):
        raise CalibrationRefused(f"light intensity: exposure {exposure_s}, albedo {albedo} and cos θ {cos_incidence} must be positive")
    return np.asarray(flat.centre_dn, float) / (exposure_s * albedo * cos_incidence)
