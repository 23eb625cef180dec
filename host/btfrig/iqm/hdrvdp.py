"""The HDR-VDP-2/3 detection model on luminance images (the stages behind `vdp`).

After Mantiuk, Kim, Rempel and Heidrich (2011), "HDR-VDP-2: a calibrated visual metric
for visibility and quality predictions in all luminance conditions", and the HDR-VDP-3
release (task 'detection'). Each stage as the paper describes it, in NumPy and OpenCV:

1. optics: the eye's modulation transfer function, a sum of four exponentials in
   spatial frequency (intra-ocular scatter, i.e. glare), applied in the Fourier domain;
2. photoreceptors and luminance masking: the response is the logarithm of the retinal
   luminance, so a band signal is a local contrast; its sensitivity follows the local
   adaptation luminance through the CSF (the de Vries-Rose fall in the dark);
3. local adaptation: the log luminance of the mean of both images blurred with a
   Gaussian of 0.165 degrees;
4. bands: a non-oriented high band, four-orientation bands one octave apart and a base
   band (`bands.py`, a Fourier-domain steerable decomposition); each band is weighted by
   the CSF at its nominal frequency (half the pixels per degree, halved per band) and at
   the local adaptation luminance, divided by the optics' MTF there (the neural CSF);
5. masking: ``D = |dB|^p / sqrt(1 + (k_self m^q + k_xo m_xo^q)^2)`` on bands in
   threshold units, the masker m the smaller of the two images' band magnitudes pooled
   over 3x3 samples (phase uncertainty), m_xo the sum over the other orientations;
6. pooling: ``D^(beta/p)`` of every band brought to full resolution and summed, the
   per-pixel probability-summation map S; the detection task's spatial total pooling
   scales it by ``sum(S) / max(S)``, so that its maximum is the whole image's summed
   visibility, and ``P = 1 - 0.5^S``.

The parameters are one set for every image (`HdrVdpParameters`), chosen against
HDR-VDP-3.0.7's maps on the reference set in tests/data/iqm-peers/ (docs/iqm.md gives the
agreement). The CSF is Barten's (`csf.py`) rather than HDR-VDP's fitted table, and the
photoreceptor stage is a logarithm rather than the spectral cone/rod model; the
sensitivity gain absorbs the difference in scale.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from btfrig.iqm import bands as bank
from btfrig.iqm.csf import barten_sensitivity

# Eye MTF (Mantiuk et al. 2011, eq. 1): sum of a_k exp(-b_k rho), rho in cycles/degree.
MTF_A = (0.424839, 0.125435, 0.391422, 0.0583102)
MTF_B = (0.028, 0.37, 37.0, 360.0)
LOCAL_ADAPTATION_DEG = 0.165
LOWEST_BASE_CPD = 0.5  # bands stop when the base band's nominal frequency would fall below this
LN_HALF = math.log(0.5)
ADAPTATION_STEP = 4  # local adaptation (a 0.165-degree blur) is computed at 1/4 resolution
# Float32 rounding of the packed FFTs: a band difference below this share of the band's
# largest value is numerical noise, not a difference between the images.
ROUNDING_FLOOR = np.float32(2e-5)


@dataclass(frozen=True)
class HdrVdpParameters:
    """The model's constants (one set for every image).

    Attributes
    ----------
    sensitivity : float
        Gain on the CSF-weighted band contrasts (the base-sensitivity correction).
    mask_p, mask_q : float
        Exponents of the excitation and of the masker (HDR-VDP-3: about 2.2 and 1.95).
    mask_self, mask_xo : float
        Gains of self-masking (same band and orientation) and cross-orientation masking.
    beta : float
        Slope of the psychometric function; bands are pooled with D^(beta / p).
    csf_correction_cpd, csf_correction : tuple of float
        Factors on the CSF at these nominal band frequencies (our Barten CSF is not
        HDR-VDP's fitted one; the factors were fitted with the other parameters).
    """

    def correction(self, frequency_cpd: float) -> float:
        """The CSF correction at a band's nominal frequency."""
        return float(np.interp(math.log2(frequency_cpd), np.log2(self.csf_correction_cpd), self.csf_correction))

    sensitivity: float = 0.0407
    mask_p: float = 2.2
    mask_q: float = 1.874
    mask_self: float = 8.44
    mask_xo: float = 3.95
    beta: float = 3.5
    # A correction of Barten's CSF towards HDR-VDP-3's, per nominal band frequency in
    # cycles/degree (interpolated in log frequency, held beyond the ends).
    csf_correction_cpd: tuple[float, ...] = (0.7, 1.4, 2.8, 5.6, 11.2, 22.4)
    csf_correction: tuple[float, ...] = (0.909, 0.654, 1.064, 1.586, 0.974, 0.931)


def optical_mtf(frequency_cpd: np.ndarray) -> np.ndarray:
    """The eye's MTF at `frequency_cpd` (float32); 1 at zero frequency."""
    rho = np.asarray(frequency_cpd, np.float32)
    out = np.zeros(rho.shape, np.float32)
    for a, b in zip(MTF_A, MTF_B):
        out += np.float32(a) * np.exp(np.float32(-b) * rho)
    return out


@functools.lru_cache(maxsize=8)
def _mtf_grid(height: int, width: int, ppd: float) -> np.ndarray:
    """The eye's MTF on the unshifted DFT grid of a padded image (cached, read-only)."""
    grid = optical_mtf(bank.spatial_frequency(height, width) * np.float32(ppd))
    grid.setflags(write=False)
    return grid


def band_levels(ppd: float, shape: tuple[int, int]) -> int:
    """Scales above the base band: as many as the frequency floor and the image size allow."""
    # the base band (scale `levels`) has nominal frequency ppd / 2**(levels + 1)
    by_frequency = int(math.floor(math.log2(max(ppd / LOWEST_BASE_CPD, 2.0)))) - 1
    by_size = int(math.floor(math.log2(max(min(shape) / 8.0, 1.0))))
    return max(2, min(by_frequency, by_size))


def nominal_frequency(scale: int, ppd: float) -> float:
    """HDR-VDP's nominal band frequency: ppd/2 for the high band, halved per scale."""
    return ppd / 2.0 ** (scale + 1)


@dataclass(frozen=True)
class ScaleBands:
    """One scale's band signals of both images (log-luminance contrast) and its CSF weight."""

    scale: int
    step: int
    frequency: float  # nominal, cycles/degree
    refs: tuple[np.ndarray, ...]  # one per orientation (one for the high and base bands)
    tests: tuple[np.ndarray, ...]
    weight: np.ndarray  # CSF(nominal frequency, local adaptation) / MTF(nominal frequency)


def band_signals(ref_lum: np.ndarray, test_lum: np.ndarray, *, ppd: float, levels: int,
                 orientations: int = 4) -> tuple[list[ScaleBands], int]:
    """Stages 1-4: optics, log response, local adaptation and the CSF-weighted band split.

    Returns the scales' bands (on the padded image) and the padding border in pixels.
    """
    height, width = ref_lum.shape
    border = bank.band_step(levels)
    padded = bank.padded_shape(height + 2 * border, width + 2 * border, levels)
    bottom, right = padded[0] - height - border, padded[1] - width - border
    ref_pad = cv2.copyMakeBorder(ref_lum, border, bottom, border, right, cv2.BORDER_REFLECT)
    test_pad = cv2.copyMakeBorder(test_lum, border, bottom, border, right, cv2.BORDER_REFLECT)

    # 1. optics: both images through one complex DFT, MTF applied, back to luminance
    spectrum = bank.multiply_real(bank.forward_pair(ref_pad, test_pad), _mtf_grid(*padded, ppd))
    retina = cv2.dft(spectrum, flags=cv2.DFT_INVERSE | cv2.DFT_SCALE)
    floor = np.float32(1e-3)
    retina_ref = np.maximum(retina[:, :, 0], floor)
    retina_test = np.maximum(retina[:, :, 1], floor)
    # 3. local adaptation: log of the mean luminance, blurred over 0.165 degrees (at 1/4
    # resolution: the blur is 7 px wide at 44 px/degree, so nothing is lost)
    step = min(ADAPTATION_STEP, bank.band_step(levels))
    small = (padded[1] // step, padded[0] // step)
    mean = cv2.resize(cv2.addWeighted(retina_ref, 0.5, retina_test, 0.5, 0.0), small, interpolation=cv2.INTER_AREA)
    adapt = np.exp(cv2.GaussianBlur(np.log(mean), (0, 0), max(LOCAL_ADAPTATION_DEG * ppd / step, 0.5),
                                    borderType=cv2.BORDER_REFLECT))
    # 2. photoreceptors: log response (band signals are local contrasts)
    log_ref = cv2.log(retina_ref)
    log_test = cv2.log(retina_test)

    log_spectrum = bank.forward_pair(log_ref, log_test)
    log_spectrum[0, 0] = 0.0  # a uniform change of log luminance is no contrast
    by_scale: dict[int, list] = {}
    for band in bank.filter_bank(*padded, levels, orientations):
        by_scale.setdefault(band.scale, []).append(band)
    out = []
    for scale, group in by_scale.items():
        step = group[0].step
        crop = bank.crop_spectrum(log_spectrum, step)
        shape = (padded[0] // step, padded[1] // step)
        frequency = np.float32(nominal_frequency(scale, ppd))
        weight = (barten_sensitivity(frequency, adapt) / optical_mtf(frequency)).astype(np.float32)
        if weight.shape != shape:
            smaller = shape[0] < weight.shape[0]
            weight = cv2.resize(weight, (shape[1], shape[0]),
                                interpolation=cv2.INTER_AREA if smaller else cv2.INTER_LINEAR)
        pairs = [bank.band_pair(crop, band, padded) for band in group]
        out.append(ScaleBands(scale, step, float(frequency), tuple(r for r, _ in pairs), tuple(t for _, t in pairs),
                              weight))
    return out, border


def pooled_bands(scales: list[ScaleBands], border: int, height: int, width: int,
                 params: HdrVdpParameters) -> np.ndarray:
    """Stages 5-6 up to the per-pixel map S: masking, then D^(beta/p) summed over the bands."""
    p, q = float(params.mask_p), float(params.mask_q)
    pool_exponent = float(params.beta / params.mask_p)
    # maskers: the smaller of the two band magnitudes, over 3x3 samples, to the power q
    maskers = [[cv2.pow(cv2.blur(cv2.min(np.abs(r), np.abs(t)), (3, 3), borderType=cv2.BORDER_REFLECT), q)
                for r, t in zip(bands.refs, bands.tests)] for bands in scales]
    sums = [group[0] if len(group) == 1 else sum(group) for group in maskers]
    total = np.zeros((height, width), np.float32)
    for index, bands in enumerate(scales):
        # In threshold units (divided by the noise N = 1 / (gain * nCSF)):
        # D = |dB|^p w^p / sqrt(1 + ((k_self m^q + k_xo m_xo^q) w^p)^2), m on the raw band
        # scale. (Masking across neighbouring scales, HDR-VDP-2's k_xn, did not bring the
        # maps closer to HDR-VDP-3's on the reference set, so it is left out.)
        gain = params.sensitivity * params.correction(bands.frequency)
        weight_p = cv2.pow(bands.weight * np.float32(gain), p)
        band_sum = np.zeros(bands.weight.shape, np.float32)
        for r, t, own in zip(bands.refs, bands.tests, maskers[index]):
            mask = np.float32(params.mask_self) * own
            if len(maskers[index]) > 1:
                mask += np.float32(params.mask_xo) * (sums[index] - own)
            mask *= weight_p
            floor = float(ROUNDING_FLOOR * max(float(np.abs(r).max()), float(np.abs(t).max())))
            difference = cv2.threshold(cv2.absdiff(t, r), floor, 0.0, cv2.THRESH_TOZERO)[1]
            d = cv2.multiply(cv2.pow(difference, p), weight_p)
            d = cv2.divide(d, cv2.sqrt(cv2.multiply(mask, mask) + np.float32(1.0)))
            band_sum += cv2.pow(d, pool_exponent)
        total += _to_image(band_sum, bands.step, border, height, width)
    return total


def visibility_map(ref_lum: np.ndarray, test_lum: np.ndarray, *, ppd: float, levels: int,
                   params: HdrVdpParameters, orientations: int = 4) -> np.ndarray:
    """Per-pixel probability-summation map S (float32, (H, W)) before spatial pooling."""
    scales, border = band_signals(ref_lum, test_lum, ppd=ppd, levels=levels, orientations=orientations)
    return pooled_bands(scales, border, *ref_lum.shape, params)


def _to_image(band: np.ndarray, step: int, border: int, height: int, width: int) -> np.ndarray:
    """A band's map (sampled every `step` pixels of the padded image) at the image's pixels."""
    if step > 1:
        band = cv2.resize(band, (band.shape[1] * step, band.shape[0] * step), interpolation=cv2.INTER_LINEAR)
    return band[border:border + height, border:border + width]


def pooled_probability(visibility: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """The detection task's P map: S scaled by sum(S)/max(S) over the (masked) pixels, then 1 - 0.5^S."""
    values = visibility if mask is None else visibility[mask]
    top = float(values.max()) if values.size else 0.0
    if top <= 0:
        return np.zeros(visibility.shape, np.float32)
    scale = np.float32(float(values.sum(dtype=np.float64)) / top)
    out = -np.expm1(np.float32(LN_HALF) * scale * visibility).astype(np.float32)
    if mask is not None:
        out[~mask] = 0.0
    return out
