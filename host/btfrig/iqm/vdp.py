"""Visible Difference Predictor: HDR-VDP-2/3 by default, Daly's VDP as an option.

``model="hdrvdp"`` (default) follows Mantiuk, Kim, Rempel and Heidrich (2011, HDR-VDP-2)
and the HDR-VDP-3 release, task 'detection': optics (eye MTF), the joint rod-cone
photoreceptor response, local adaptation, HDR-VDP's steerable pyramid with the neural
CSF at each band's nominal frequency and the local luminance, self- and
cross-orientation masking, and the signed band responses pooled through the pyramid's
reconstruction with the detection task's spatial total pooling (`hdrvdp.py`). Its
parameters are the release's, with one sensitivity factor fitted against HDR-VDP-3.0.7
on the reference pairs in tests/data/iqm-peers/; docs/iqm.md tabulates the agreement.

``model="daly"`` is the earlier Daly-style VDP (after Daly 1993), kept because its
calibration is exact and local: a Gabor patch at the model's own CSF threshold gives
P = 0.5 at its peak, whatever the rest of the image holds. Its stages:

1. display model (`display.py`): display values -> luminance in cd/m^2, pixels/degree;
2. luminance adaptation: a global adapting luminance shapes the CSF, and a local one
   (the reference blurred over about half a degree) turns band signals into local band
   contrast (Peli 1990) and rescales each band's sensitivity to the local level;
3. contrast sensitivity (`csf.py`): Barten's CSF applied in the frequency domain, as in
   Daly's VDP, so its normalisation is exact and continuous in frequency;
4. multi-scale oriented decomposition (`bands.py`): octave bands x 4 orientations;
5. masking (`masking.py`): Daly's threshold elevation with mutual masking;
6. psychometric function and probability summation across bands (`masking.py`).

Its CSF is multiplied by the filter bank's summation correction (see
`bands.summation_correction`), so a sinusoidal grating or Gabor patch of Michelson
contrast ``1 / S(f, La)`` (`csf.threshold_contrast`) at any frequency and orientation
gives P = 0.5 at its peak, on a uniform background.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import cv2
import numpy as np

from btfrig.iqm import bands as bank
from btfrig.iqm import hdrvdp
from btfrig.iqm._validate import as_pair, require_min_size
from btfrig.iqm.csf import DEFAULT_FIELD_DEG, barten_sensitivity
from btfrig.iqm.display import ViewingConditions, viewing_or_default
from btfrig.iqm.masking import detection_probability, threshold_elevation

MODELS = ("hdrvdp", "daly")
MIN_SIDE = 32  # pixels: with 2 scales the residue (every 4 px) keeps 8 samples
LOWEST_BAND_CPD = 0.5  # no oriented band is centred below this frequency
LOCAL_ADAPTATION_DEG = 0.5  # sigma of the local adaptation blur, in degrees
# Float32 rounding of the packed FFT: a band difference below this share of the band's
# largest value is numerical noise, not a difference between the images.
ROUNDING_FLOOR = np.float32(2e-5)


@dataclass(frozen=True)
class VdpResult:
    """Result of `vdp`.

    Attributes
    ----------
    probability_map : float32 array (H, W)
        Probability of detecting a difference at each pixel, in [0, 1].
    p75_share : float
        Share of pixels with P > 0.75.
    p95_share : float
        Share of pixels with P > 0.95.
    detection_probability : float
        Probability that the difference is seen anywhere in the image (HDR-VDP's P_det;
        for the Daly model the map's maximum).
    visibility_map : float32 array (H, W) or None
        HDR-VDP model: the per-pixel probability-summation map S before spatial pooling
        (``P = 1 - 0.5 ** (S * sum(S) / max(S))``); None for the Daly model.
    """

    probability_map: np.ndarray
    p75_share: float
    p95_share: float
    detection_probability: float = 0.0
    visibility_map: np.ndarray | None = None


@dataclass(frozen=True)
class VdpOptions:
    """Model parameters shared by `vdp` and `vabiqm` (see `vdp` for their meaning)."""

    ppd: float
    levels: int
    orientations: int = 4
    beta: float = 3.5
    masking_slope: float = 0.7
    sensitivity_scale: float = 1.0
    field_deg: float = DEFAULT_FIELD_DEG
    model: str = "hdrvdp"

    @property
    def hdrvdp_parameters(self) -> hdrvdp.HdrVdpParameters:
        base = hdrvdp.HdrVdpParameters()
        return dataclasses.replace(base, sensitivity=base.sensitivity * self.sensitivity_scale, beta=self.beta)


def default_levels(ppd: float, shape: tuple[int, int]) -> int:
    """Scales above the residue: down to LOWEST_BAND_CPD, and as the image size allows."""
    # the lowest oriented scale, levels - 1, peaks at 0.25 / 2**(levels - 1) cycles/pixel;
    # the residue is sampled every 2**levels pixels and keeps at least 8 samples
    by_frequency = 1 + int(math.floor(math.log2(max(0.25 * ppd / LOWEST_BAND_CPD, 1.0))))
    by_size = int(math.floor(math.log2(max(min(shape) / 8.0, 1.0))))
    return max(2, min(by_frequency, by_size))


def vdp(
    reference,
    test,
    *,
    viewing: ViewingConditions | None = None,
    model: str = "hdrvdp",
    levels: int | None = None,
    orientations: int = 4,
    beta: float = 3.5,
    masking_slope: float = 0.7,
    sensitivity_scale: float = 1.0,
    adaptation_luminance: float | None = None,
    field_deg: float = DEFAULT_FIELD_DEG,
) -> VdpResult:
    """Per-pixel probability that an observer sees a difference between two images.

    Parameters
    ----------
    reference, test : array (H, W) or (H, W, 3)
        Display values (sRGB unless ``viewing.linear``), same shape. At least 32 px on
        each side.
    viewing : ViewingConditions, optional
        Display, pixels per degree, value range and coding; default
        ``ViewingConditions()``: 24-inch 1920x1080 at 0.7 m, 100 cd/m^2 peak,
        0.5 cd/m^2 black (the thesis's set-up), integer images at their full range.
    model : {"hdrvdp", "daly"}, default "hdrvdp"
        HDR-VDP-2/3 (Mantiuk et al. 2011; agrees with HDR-VDP-3.0.7, see docs/iqm.md) or
        the Daly-style VDP (see the module docstring).
    levels : int, optional
        HDR-VDP: oriented levels of the steerable pyramid (>= 2), between the high band
        and the base band, which is sampled every 2**levels pixels; by default HDR-VDP's
        ceil(log2(ppd)) - 2, as far as the image size allows (a base band of >= 8
        samples): 4 at 44 px/degree. Daly: octave scales above the low-pass residue
        (>= 2), scale 0 the non-oriented high band; by default down to oriented bands
        centred at >= 0.5 cycles/degree: 5 at 44 px/degree.
    orientations : int, default 4
        Daly model: orientations per scale (0, 45, 90, 135 degrees for 4). The HDR-VDP
        model's pyramid has HDR-VDP's four.
    beta : float, default 3.5
        Slope of the psychometric function, also the probability-summation exponent.
    masking_slope : float, default 0.7
        Daly model: slope of the threshold elevation above threshold (0.65 to 1.0 in
        Daly 1993).
    sensitivity_scale : float, default 1.0
        Multiplies the model's sensitivity (an observer more or less sensitive).
    adaptation_luminance : float, optional
        Daly model: global adapting luminance in cd/m^2 that shapes the CSF; default the
        geometric mean of the reference luminance.
    field_deg : float, default 10.0
        Daly model: field size X0 of Barten's CSF in degrees.

    Returns
    -------
    VdpResult
        ``probability_map`` (float32, (H, W), in [0, 1]), ``p75_share`` and
        ``p95_share`` (shares of pixels with P > 0.75 and > 0.95; the statistics of
        the HDR-VDP reports used in Azari 2018, chapters 6 and 7),
        ``detection_probability`` and, for HDR-VDP, ``visibility_map``.

    References
    ----------
    Mantiuk, R., Kim, K. J., Rempel, A. G., Heidrich, W. (2011). HDR-VDP-2: a calibrated
    visual metric for visibility and quality predictions in all luminance conditions.
    *ACM Trans. Graph.* 30(4), 40.
    Daly, S. (1993). The visible differences predictor: an algorithm for the assessment of
    image fidelity. In A. B. Watson (ed.), *Digital Images and Human Vision*, MIT Press,
    179-206.
    Barten, P. G. J. (1999). *Contrast Sensitivity of the Human Eye and Its Effects on
    Image Quality*. SPIE Press.

    Examples
    --------
    >>> import numpy as np
    >>> from btfrig.iqm.display import Display, ViewingConditions
    >>> rng = np.random.default_rng(0)
    >>> reference = rng.integers(60, 190, (128, 128)).astype(np.uint8)
    >>> test = reference.copy()
    >>> test[32:64, 32:64] = np.clip(test[32:64, 32:64] + rng.normal(0, 30, (32, 32)), 0, 255).astype(np.uint8)
    >>> result = vdp(reference, test, viewing=ViewingConditions(display=Display(black_level=1.0), ppd=44.81))
    >>> result.probability_map.shape
    (128, 128)
    >>> inside = result.probability_map[32:64, 32:64].mean()
    >>> outside = result.probability_map[96:, 96:].mean()
    >>> bool(inside > 0.5 > outside), round(result.detection_probability, 2)
    (True, 1.0)
    >>> vdp(reference, reference).p75_share
    0.0
    """
    ref_lum, test_lum, options = prepare(reference, test, viewing=viewing, levels=levels, orientations=orientations,
                                         beta=beta, masking_slope=masking_slope, sensitivity_scale=sensitivity_scale,
                                         field_deg=field_deg, model=model)
    if options.model == "hdrvdp":
        visibility = visibility_map(ref_lum, test_lum, options)
        probability = hdrvdp.pooled_probability(visibility)
        detection = float(probability.max()) if probability.size else 0.0
        return VdpResult(probability, share_above(probability, 0.75), share_above(probability, 0.95), detection,
                         visibility)
    if adaptation_luminance is None:
        adaptation_luminance = geometric_mean(ref_lum)
    probability = probability_map(ref_lum, test_lum, options, adaptation_luminance)
    return VdpResult(probability, share_above(probability, 0.75), share_above(probability, 0.95),
                     float(probability.max()))


def visibility_map(ref_lum: np.ndarray, test_lum: np.ndarray, options: VdpOptions) -> np.ndarray:
    """The HDR-VDP model's per-pixel visibility S on luminance images (before pooling)."""
    return hdrvdp.visibility_map(ref_lum, test_lum, ppd=options.ppd, levels=options.levels,
                                 params=options.hdrvdp_parameters)


def prepare(reference, test, *, viewing, levels, orientations, beta, masking_slope, sensitivity_scale,
            field_deg, model="hdrvdp", luminance=True) -> tuple[np.ndarray, np.ndarray, VdpOptions]:
    """Check the inputs and options; return both luminance images (or, with
    ``luminance=False``, the checked display values) and the options."""
    ref, tst = as_pair(reference, test)
    require_min_size(ref, MIN_SIDE, what="the VDP's band decomposition")
    viewing = viewing_or_default(viewing)
    ppd = viewing.pixels_per_degree
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    if not (isinstance(orientations, int) and 2 <= orientations <= 8):
        raise ValueError(f"orientations must be an integer from 2 to 8, got {orientations!r}")
    if model == "hdrvdp" and orientations != 4:
        raise ValueError(f"orientations={orientations!r}: the HDR-VDP model's pyramid has 4 orientations "
                         "(other counts are for model='daly')")
    for name, value in (("beta", beta), ("masking_slope", masking_slope),
                        ("sensitivity_scale", sensitivity_scale), ("field_deg", field_deg)):
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a positive finite number, got {value!r}")
    shape = ref.shape[:2]
    if levels is None:
        levels = hdrvdp.band_levels(ppd, shape) if model == "hdrvdp" else default_levels(ppd, shape)
    elif not isinstance(levels, int) or levels < 2:
        raise ValueError(f"levels must be an integer >= 2, got {levels!r}")
    elif min(shape) < 8 * bank.band_step(levels):
        raise ValueError(f"image is {shape[0]}x{shape[1]} pixels; {levels} VDP levels need at least "
                         f"{8 * bank.band_step(levels)} on each side")
    options = VdpOptions(ppd=ppd, levels=levels, orientations=orientations, beta=float(beta),
                         masking_slope=float(masking_slope), sensitivity_scale=float(sensitivity_scale),
                         field_deg=float(field_deg), model=model)
    if not luminance:
        return ref, tst, options
    return viewing.luminance(ref), viewing.luminance(tst), options


def geometric_mean(luminance: np.ndarray) -> float:
    """Log-average luminance: the global adaptation level."""
    return float(np.exp(np.mean(np.log(np.maximum(luminance, 1e-4), dtype=np.float64))))


def share_above(probability: np.ndarray, level: float, mask: np.ndarray | None = None) -> float:
    """Share of (masked) pixels whose probability exceeds `level`."""
    values = probability if mask is None else probability[mask]
    return float(np.count_nonzero(values > level)) / max(values.size, 1)


def probability_map(ref_lum: np.ndarray, test_lum: np.ndarray, options: VdpOptions,
                    adaptation_luminance: float) -> np.ndarray:
    """The Daly model on luminance images (cd/m^2): float32 (H, W) detection probabilities."""
    height, width = ref_lum.shape
    # The DFT makes the image periodic: a mirrored border of one coarse-band step on every
    # side keeps one edge's content from wrapping onto the opposite edge. It is a multiple
    # of that step, so the coarse bands still sample the image's own pixel grid.
    border = bank.band_step(options.levels)
    padded = bank.padded_shape(height + 2 * border, width + 2 * border, options.levels)
    bottom, right = padded[0] - height - border, padded[1] - width - border
    ref_pad = cv2.copyMakeBorder(ref_lum, border, bottom, border, right, cv2.BORDER_REFLECT)
    test_pad = cv2.copyMakeBorder(test_lum, border, bottom, border, right, cv2.BORDER_REFLECT)

    ppd = options.ppd
    weight = barten_sensitivity(bank.spatial_frequency(*padded) * np.float32(ppd), adaptation_luminance,
                                field_deg=options.field_deg)
    weight *= bank.summation_correction(*padded, options.levels, options.orientations, options.beta)
    weight *= np.float32(options.sensitivity_scale)
    spectrum = bank.multiply_real(bank.forward_pair(ref_pad, test_pad), weight)
    local = _local_adaptation(ref_pad, ppd)

    beta = np.float32(options.beta)
    summed: np.ndarray | None = None
    current_step = current_scale = -1
    for band in reversed(bank.filter_bank(*padded, options.levels, options.orientations)):
        shape = (padded[0] // band.step, padded[1] // band.step)
        if summed is None:
            summed = np.zeros(shape, np.float32)
        elif band.step != current_step:
            summed = bank.upsample2(summed, shape)
        if band.step != current_step:
            crop = bank.crop_spectrum(spectrum, band.step)
            current_step = band.step
        if band.scale != current_scale:  # the orientations of a scale share these
            factor = _contrast_factor(local, band.centre * ppd, adaptation_luminance, shape, options.field_deg)
            current_scale = band.scale
        ref_band, test_band = bank.band_pair(crop, band, padded)
        ref_band = cv2.multiply(ref_band, factor)
        test_band = cv2.multiply(test_band, factor)
        ref_abs = np.abs(ref_band)
        test_abs = np.abs(test_band)
        floor = float(ROUNDING_FLOOR * max(ref_abs.max(), test_abs.max()))
        difference = cv2.absdiff(test_band, ref_band)
        difference = cv2.threshold(difference, floor, 0.0, cv2.THRESH_TOZERO)[1]
        elevation = threshold_elevation(cv2.min(ref_abs, test_abs), slope=options.masking_slope)
        ratio = cv2.divide(difference, elevation)
        summed += np.power(ratio, beta, out=ratio)
    return detection_probability(summed[border:border + height, border:border + width])


def _local_adaptation(ref_pad: np.ndarray, ppd: float) -> np.ndarray:
    """Local adapting luminance at 1/4 resolution: the reference blurred over ~0.5 deg."""
    small = cv2.resize(ref_pad, (ref_pad.shape[1] // 4, ref_pad.shape[0] // 4), interpolation=cv2.INTER_AREA)
    sigma = max(LOCAL_ADAPTATION_DEG * ppd / 4.0, 0.5)
    return np.maximum(cv2.GaussianBlur(small, (0, 0), sigma, borderType=cv2.BORDER_REFLECT), np.float32(1e-4))


def _contrast_factor(local: np.ndarray, centre_cpd: float, adaptation_luminance: float,
                     shape: tuple[int, int], field_deg: float) -> np.ndarray:
    """Per-pixel factor turning a CSF-weighted band signal into threshold units.

    Divides by the local adapting luminance (band contrast) and rescales the CSF from the
    global adaptation level to the local one at the band's centre frequency.
    """
    centre = np.float32(max(centre_cpd, 1e-3))
    ratio = barten_sensitivity(centre, local, field_deg=field_deg) / barten_sensitivity(
        centre, adaptation_luminance, field_deg=field_deg)
    factor = (ratio / local).astype(np.float32)
    interpolation = cv2.INTER_AREA if shape[0] < factor.shape[0] else cv2.INTER_LINEAR
    return cv2.resize(factor, (shape[1], shape[0]), interpolation=interpolation)
