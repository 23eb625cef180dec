"""Visual Discrimination Model after Lubin (1995), the Sarnoff JND model.

Each image goes through the same front end:

1. display model: values -> luminance (cd/m^2) and pixels per degree (`display.py`);
2. optics: a Gaussian point spread function of the eye (default 1 arcmin FWHM);
3. Laplacian pyramid (Burt and Adelson 1983) whose levels are divided by the Gaussian
   level two octaves down: local band-limited contrast (Peli 1990);
4. oriented channels: an even/odd (quadrature) pair of oriented filters at 0, 45, 90 and
   135 degrees on each level; the channel response is their energy;
5. CSF normalisation: the channel's contrast amplitude times Barten's sensitivity at the
   level's peak frequency and the local luminance, i.e. in threshold units;
6. sigmoid transducer T(a) = 2 a^p / (1 + a^(p - q)) (accelerating below threshold,
   compressive above: masking), with T(1) = 1, then a small spatial pooling;
7. distance: |T_test - T_ref| per channel, combined across channels by Minkowski pooling
   (exponent 2.4 in Lubin 1995) into a JND map, and over the map into one JND value.

A difference of one JND is one just-noticeable difference: a grating at the CSF
threshold against a blank field gives about 1 JND.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from btfrig.iqm._validate import as_pair, require_min_size
from btfrig.iqm.csf import DEFAULT_FIELD_DEG, barten_sensitivity
from btfrig.iqm.display import ViewingConditions, viewing_or_default

ORIENTATIONS_DEG = (0.0, 45.0, 90.0, 135.0)
LEVEL_PEAK_CYCLES_PER_PIXEL = 0.25  # peak of the Burt-Adelson Laplacian level 0 (approx.)
# The Laplacian levels and oriented filters pass only part of a grating's contrast to any
# one channel; this gain brings a Gabor at the CSF threshold to about 1 JND (checked at
# 2 to 8 cycles/degree in tests/test_iqm_vdm.py).
CHANNEL_GAIN = 2.0
# Float32 ulp differences (SIMD vs scalar paths) between two identical images' channels.
ROUNDING_FLOOR = np.float32(1e-5)


@dataclass(frozen=True)
class VdmResult:
    """Result of `vdm`.

    Attributes
    ----------
    jnd_map : float32 array (H, W)
        Just-noticeable differences per pixel (0 where the images agree).
    jnd : float
        The map pooled over all pixels: (mean(jnd_map ** Q)) ** (1 / Q).
    """

    jnd_map: np.ndarray
    jnd: float


def vdm(
    reference,
    test,
    *,
    viewing: ViewingConditions | None = None,
    levels: int = 6,
    optics_fwhm_arcmin: float = 1.0,
    transducer_exponents: tuple[float, float] = (2.0, 0.5),
    channel_exponent: float = 2.4,
    spatial_exponent: float = 2.4,
    field_deg: float = DEFAULT_FIELD_DEG,
) -> VdmResult:
    """JND map and scalar JND between two images (Lubin's Visual Discrimination Model).

    Parameters
    ----------
    reference, test : array (H, W) or (H, W, 3)
        Display values (sRGB unless `linear`), same shape; at least ``4 * 2**levels``
        pixels on each side (256 for 6 levels).
    viewing : ViewingConditions, optional
        Display, pixels per degree, value range and coding; default
        ``ViewingConditions()`` (24-inch 1920x1080 at 0.7 m, integer images at their
        full range).
    levels : int, default 6
        Laplacian pyramid levels analysed. Lubin uses 7; at 44 px/deg a 7th level would
        peak at 0.17 cycles/degree, where sensitivity is low, and 6 keeps 256-px images
        in reach. The image must be at least ``4 * 2**levels`` pixels on its shorter side.
    optics_fwhm_arcmin : float, default 1.0
        Full width at half maximum of the eye's Gaussian point spread function.
    transducer_exponents : (float, float), default (2.0, 0.5)
        Exponents p and q of the sigmoid transducer T(a) = 2 a^p / (1 + a^(p - q)).
    channel_exponent : float, default 2.4
        Minkowski exponent across channels (levels x orientations), Lubin's Q = 2.4.
    spatial_exponent : float, default 2.4
        Minkowski exponent for pooling the JND map into `jnd`; larger values approach
        the map's maximum.
    field_deg : float, default 10.0
        Field size of Barten's CSF, in degrees.

    Returns
    -------
    VdmResult
        ``jnd_map`` (float32, (H, W)) and ``jnd`` (float).

    References
    ----------
    Lubin, J. (1995). A visual discrimination model for imaging system design and
    evaluation. In E. Peli (ed.), *Vision Models for Target Detection and Recognition*,
    World Scientific, 245-283.
    Burt, P. J., Adelson, E. H. (1983). The Laplacian pyramid as a compact image code.
    *IEEE Trans. Communications* 31(4), 532-540.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> reference = rng.integers(40, 200, (256, 256)).astype(np.uint8)
    >>> faint = np.clip(reference + rng.normal(0, 2, reference.shape), 0, 255).astype(np.uint8)
    >>> strong = np.clip(reference + rng.normal(0, 20, reference.shape), 0, 255).astype(np.uint8)
    >>> vdm(reference, reference).jnd
    0.0
    >>> bool(vdm(reference, faint).jnd < vdm(reference, strong).jnd)
    True
    """
    ref, tst = as_pair(reference, test)
    if not isinstance(levels, int) or not 1 <= levels <= 10:
        raise ValueError(f"levels must be an integer from 1 to 10, got {levels!r}")
    require_min_size(ref, 4 * 2**levels, what=f"a {levels}-level VDM pyramid")
    for name, value in (("optics_fwhm_arcmin", optics_fwhm_arcmin), ("channel_exponent", channel_exponent),
                        ("spatial_exponent", spatial_exponent), ("field_deg", field_deg)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    p, q = transducer_exponents
    if not (p > q > 0):
        raise ValueError(f"transducer_exponents (p, q) need p > q > 0, got {transducer_exponents!r}")
    viewing = viewing_or_default(viewing)
    ppd = viewing.pixels_per_degree

    ref_channels = _channels(viewing.luminance(ref), ppd, levels, optics_fwhm_arcmin, field_deg, p, q)
    test_channels = _channels(viewing.luminance(tst), ppd, levels, optics_fwhm_arcmin, field_deg, p, q)
    shape = ref.shape[:2]
    total = np.zeros(shape, np.float32)
    exponent = np.float32(channel_exponent)
    for level, (ref_level, test_level) in enumerate(zip(ref_channels, test_channels)):
        level_sum = np.zeros(ref_level[0].shape, np.float32)
        for r, t in zip(ref_level, test_level):
            difference = cv2.absdiff(r, t)
            difference[difference <= ROUNDING_FLOOR * cv2.max(r, t)] = 0.0
            level_sum += np.power(difference, exponent)
        total += _expand(level_sum, level, shape)
    jnd_map = np.power(total, np.float32(1.0 / channel_exponent))
    jnd = float(np.mean(np.power(jnd_map.astype(np.float64), spatial_exponent)) ** (1.0 / spatial_exponent))
    return VdmResult(jnd_map.astype(np.float32), jnd)


def _channels(luminance: np.ndarray, ppd: float, levels: int, optics_fwhm_arcmin: float, field_deg: float,
              p: float, q: float) -> list[list[np.ndarray]]:
    """Transducer outputs per level and orientation for one image."""
    sigma_px = optics_fwhm_arcmin / 60.0 / 2.3548 * ppd
    retina = cv2.GaussianBlur(luminance, (0, 0), sigma_px) if sigma_px > 0.05 else luminance
    gaussian = [retina]
    for _ in range(levels + 2):
        gaussian.append(cv2.pyrDown(gaussian[-1]))
    out = []
    for level in range(levels):
        current = gaussian[level]
        size = (current.shape[1], current.shape[0])
        laplacian = current - cv2.pyrUp(gaussian[level + 1], dstsize=size)
        # local mean luminance two octaves down, brought back to this level's size
        mean = cv2.pyrUp(cv2.pyrUp(gaussian[level + 2], dstsize=(gaussian[level + 1].shape[1],
                                                                  gaussian[level + 1].shape[0])), dstsize=size)
        mean = np.maximum(mean, np.float32(1e-3))
        contrast = laplacian / mean
        centre_cpd = LEVEL_PEAK_CYCLES_PER_PIXEL * ppd / 2**level
        sensitivity = barten_sensitivity(np.float32(centre_cpd), mean, field_deg=field_deg)
        channels = []
        for theta in ORIENTATIONS_DEG:
            even, odd = _oriented_pair(theta)
            e = cv2.filter2D(contrast, -1, even, borderType=cv2.BORDER_REFLECT)
            o = cv2.filter2D(contrast, -1, odd, borderType=cv2.BORDER_REFLECT)
            amplitude = cv2.magnitude(e, o) * sensitivity  # contrast in threshold units
            amplitude *= np.float32(CHANNEL_GAIN)
            response = _transducer(amplitude, p, q)
            channels.append(cv2.GaussianBlur(response, (5, 5), 1.0, borderType=cv2.BORDER_REFLECT))
        out.append(channels)
    return out


def _transducer(amplitude: np.ndarray, p: float, q: float) -> np.ndarray:
    """Sigmoid T(a) = 2 a^p / (1 + a^(p - q)); T(0) = 0, T(1) = 1, ~2 a^q for large a."""
    numerator = np.power(amplitude, np.float32(p))
    return (np.float32(2.0) * numerator / (np.float32(1.0) + np.power(amplitude, np.float32(p - q)))).astype(np.float32)


_PAIRS: dict[float, tuple[np.ndarray, np.ndarray]] = {}


def _oriented_pair(theta_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Even and odd oriented filters tuned to the Laplacian level's peak (4 px period).

    Scaled so that a sinusoid at the peak frequency and orientation of amplitude c gives
    an energy amplitude sqrt(even^2 + odd^2) of c.
    """
    if theta_deg not in _PAIRS:
        radius = 4
        y, x = np.mgrid[-radius:radius + 1, -radius:radius + 1].astype(np.float64)
        angle = math.radians(theta_deg)
        across = x * math.cos(angle) + y * math.sin(angle)  # along the grating's modulation
        envelope = np.exp(-(x * x + y * y) / (2 * 1.6**2))
        phase = 2 * math.pi * LEVEL_PEAK_CYCLES_PER_PIXEL * across
        even = envelope * np.cos(phase)
        even -= envelope * even.sum() / envelope.sum()  # zero DC
        odd = envelope * np.sin(phase)
        gain = 0.5 * (np.abs((even * np.cos(phase)).sum()) + np.abs((odd * np.sin(phase)).sum()))
        _PAIRS[theta_deg] = ((even / gain).astype(np.float32), (odd / gain).astype(np.float32))
    return _PAIRS[theta_deg]


def _expand(image: np.ndarray, level: int, shape: tuple[int, int]) -> np.ndarray:
    """Bring a level-`level` map back to the full image size."""
    if level == 0:
        return image
    return cv2.resize(image, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR)
