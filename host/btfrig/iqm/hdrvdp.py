"""The HDR-VDP-2/3 detection model on luminance images (the stages behind `vdp`).

After Mantiuk, Kim, Rempel and Heidrich (2011), "HDR-VDP-2: a calibrated visual metric
for visibility and quality predictions in all luminance conditions", and the HDR-VDP-3
release (task 'detection', parameters of its 2020 calibration). Stage by stage:

1. optics: the eye's MTF (`hdrvdp_csf.optical_mtf`) applied in the Fourier domain to
   the image mirrored at its borders (HDR-VDP pads symmetrically);
2. photoreceptors: the response t(L), the integral of the joint rod-cone sensitivity
   over log luminance (`hdrvdp_csf.photoreceptor_response`), scaled by the detection
   task's base sensitivity correction (the release's 10^-1; fitted here, 0.0789);
3. local adaptation: each image's log retinal luminance blurred with a Gaussian of
   0.165 degrees, the two adapted luminances averaged;
4. bands: HDR-VDP's steerable pyramid of the responses (`spyr.py`: a high band, four
   oriented levels, a base band whose mean is removed); the neural noise of a band is
   1 / nCSF at the band's nominal frequency (ppd/2 for the high band, halved per band)
   and the local adaptation luminance; for the base band, at the frequency where its
   difference has most energy and the image's log-mean adaptation luminance;
5. masking: ``D = sign(dB) |dB|^p / sqrt(N^(2p) + (k_self m^q + k_xo m_xo^q)^2)``, the
   masker m the smaller of the two images' band magnitudes averaged over 3x3 samples,
   m_xo the other orientations' maskers summed (no masking across levels);
6. pooling: each band's ``sign(D) |D|^(beta/p)`` put back together through the
   pyramid's reconstruction; the absolute value is the per-pixel visibility S, which the
   detection task's spatial total pooling scales by ``sum(S) / max(S)``; ``P = 1 - 0.5^S``.

The parameters are the release's (`HdrVdpParameters`) except where our implementation
differs and one global factor was fitted (see its docstring; docs/iqm.md gives the fit
and the agreement with HDR-VDP-3.0.7).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

from btfrig.iqm import spyr
from btfrig.iqm.hdrvdp_csf import csf_table, neural_csf, optical_mtf, photoreceptor_response

LOCAL_ADAPTATION_DEG = 0.165
LN_HALF = math.log(0.5)
ADAPTATION_STEP = 4  # local adaptation (a 0.165-degree blur) is computed at 1/4 resolution
BORDER_SAMPLES = 1  # mirrored border, in samples of the base band (at least; the DFT size adds more)
# Float32 rounding of the packed FFTs (two of them, the optics' and the bands', with the
# photoreceptor non-linearity between): a band difference below this share of the band's
# largest value is numerical noise, not a difference between the images (identical
# images reach 2e-5; a difference of 1e-4 of a band's peak is far below threshold).
ROUNDING_FLOOR = np.float32(1e-4)


@dataclass(frozen=True)
class HdrVdpParameters:
    """The model's constants (one set for every image).

    HDR-VDP-3.0's 'detection' values (stored there as log10): p = 2.2,
    q = 10^0.290256, k_self = 10^1.73128, k_xo = 10^0.816109, beta = 3.5. The one fitted
    value is the sensitivity: the release's base correction is 10^-1; 0.0789 (-1.103 in
    log10, 2 dB less sensitive) brings our shares closest to HDR-VDP-3.0.7's on the 38
    reference pairs (scripts/fit_hdrvdp.py; fitted on either half of the pairs it is
    0.0770 or 0.0821). It absorbs what differs in our implementation: a Fourier-domain
    pyramid with ideal raised-cosine profiles instead of the release's 9- and 17-tap
    spatial filters, the joint rod-cone response instead of separate cone and rod
    responses, and borders mirrored once around a padded frame (at least one base-band
    sample) rather than at every pyramid level.

    Attributes
    ----------
    sensitivity : float
        Gain on the photoreceptor response (the base sensitivity correction).
    mask_p, mask_q : float
        Exponents of the excitation and of the masker.
    mask_self, mask_xo : float
        Gains of self-masking (same band and orientation) and cross-orientation masking.
    beta : float
        Slope of the psychometric function; bands are pooled with D^(beta / p).
    """

    sensitivity: float = 0.0789
    mask_p: float = 2.2
    mask_q: float = 10**0.290256
    mask_self: float = 10**1.73128
    mask_xo: float = 10**0.816109
    beta: float = 3.5


def band_levels(ppd: float, shape: tuple[int, int]) -> int:
    """Oriented levels of the pyramid (HDR-VDP's height): 4 at 44.8 px/degree."""
    return spyr.pyramid_height(ppd, shape)


@functools.lru_cache(maxsize=8)
def _mtf_grid(height: int, width: int, ppd: float) -> np.ndarray:
    """The eye's MTF on the unshifted DFT grid of a padded image (cached, read-only)."""
    fy = np.fft.fftfreq(height).astype(np.float32)[:, None]
    fx = np.fft.fftfreq(width).astype(np.float32)[None, :]
    grid = optical_mtf(np.sqrt(fy * fy + fx * fx) * np.float32(ppd))
    grid.setflags(write=False)
    return grid


@dataclass(frozen=True)
class BandSignals:
    """Both images' pyramid bands (photoreceptor-response units) and each band's nCSF."""

    bank: tuple  # spyr.PyramidBand per band
    refs: tuple[np.ndarray, ...]
    tests: tuple[np.ndarray, ...]
    csf: tuple  # per band: nCSF map at the band's sampling, or one number (base band)
    border: int
    shape: tuple[int, int]  # the padded image's


def band_signals(ref_lum: np.ndarray, test_lum: np.ndarray, *, ppd: float, levels: int) -> BandSignals:
    """Stages 1-4 on luminance images (cd/m^2): optics, photoreceptors, adaptation, bands."""
    height, width = ref_lum.shape
    base_step = 2**levels
    border = BORDER_SAMPLES * base_step
    padded = spyr.padded_shape(height + 2 * border, width + 2 * border, levels)
    bottom, right = padded[0] - height - border, padded[1] - width - border
    ref_pad = cv2.copyMakeBorder(ref_lum, border, bottom, border, right, cv2.BORDER_REFLECT)
    test_pad = cv2.copyMakeBorder(test_lum, border, bottom, border, right, cv2.BORDER_REFLECT)

    # 1. optics: both images through one complex DFT, the MTF applied (MTF(0) = 1, so the
    # reference's mean is taken out and put back: float32 rounding then follows the
    # image's contrasts rather than its level, and identical images stay identical)
    level = np.float32(cv2.mean(ref_pad)[0])
    spectrum = spyr.forward_pair(ref_pad - level, test_pad - level)
    spectrum = (spectrum.view(np.complex64)[:, :, 0] * _mtf_grid(*padded, ppd)).view(np.float32).reshape(
        spectrum.shape)
    retina = cv2.dft(spectrum, flags=cv2.DFT_INVERSE | cv2.DFT_SCALE)
    retina += level
    floor = np.float32(1e-5)
    retina_ref, retina_test = (np.maximum(channel, floor) for channel in cv2.split(retina))

    # 3. local adaptation: each image's log luminance blurred over 0.165 degrees (at 1/4
    # resolution: the blur is 7 px wide at 44 px/degree), the two averaged
    step = min(ADAPTATION_STEP, base_step)
    small = (padded[1] // step, padded[0] // step)
    sigma = max(LOCAL_ADAPTATION_DEG * ppd / step, 0.5)
    adapted = [np.exp(cv2.GaussianBlur(np.log(cv2.resize(r, small, interpolation=cv2.INTER_AREA)), (0, 0), sigma,
                                       borderType=cv2.BORDER_REFLECT)) for r in (retina_ref, retina_test)]
    adapt = cv2.addWeighted(adapted[0], 0.5, adapted[1], 0.5, 0.0)
    log_adapt = np.log10(adapt)

    # 2. photoreceptors, then 4. the pyramid (the DC removed: HDR-VDP removes the base
    # band's mean, which matters for masking); the responses are offset by the
    # reference's mean first, for the same reason as above
    ref_response = photoreceptor_response(retina_ref)
    offset = np.float32(cv2.mean(ref_response)[0])
    response = spyr.forward_pair(ref_response - offset, photoreceptor_response(retina_test) - offset)
    response[0, 0] = 0.0
    bank = spyr.filter_bank(*padded, levels)
    pairs = spyr.analyse_pair(response, bank)
    frequencies = spyr.nominal_frequencies(levels, ppd)
    # per-band neural noise N^(2p) needs nCSF per pixel: looked up on the adaptation map's
    # grid (1/4 resolution) and brought to each band's sampling
    csf = []
    maps: dict[tuple[int, tuple[int, int]], np.ndarray] = {}
    for band, (ref_band, test_band) in zip(bank, pairs):
        if band.level == levels:  # base band: its dominant frequency, the log-mean luminance
            inner = slice(border // base_step, (border + height) // base_step)
            inner_w = slice(border // base_step, (border + width) // base_step)
            diff = (test_band - ref_band)[inner, inner_w]
            power = np.abs(np.fft.fft2(diff))
            power[0, 0] = 0.0
            row, col = np.unravel_index(int(np.argmax(power)), power.shape)
            rho = math.hypot(np.fft.fftfreq(power.shape[0])[row], np.fft.fftfreq(power.shape[1])[col]) * ppd / base_step
            lum = 10.0 ** float(np.mean(log_adapt[border // step:(border + height) // step,
                                                  border // step:(border + width) // step]))
            csf.append(float(neural_csf(rho, lum)))
            continue
        key = (band.level, ref_band.shape)
        if key not in maps:
            grid, values = csf_table(frequencies[band.level + 1])
            sensitivity = np.interp(log_adapt, grid, values).astype(np.float32)
            if sensitivity.shape != ref_band.shape:
                smaller = ref_band.shape[0] < sensitivity.shape[0]
                sensitivity = cv2.resize(sensitivity, (ref_band.shape[1], ref_band.shape[0]),
                                         interpolation=cv2.INTER_AREA if smaller else cv2.INTER_LINEAR)
            maps[key] = sensitivity
        csf.append(maps[key])
    return BandSignals(bank, tuple(r for r, _ in pairs), tuple(t for _, t in pairs), tuple(csf), border, padded)


def pooled_bands(signals: BandSignals, height: int, width: int, params: HdrVdpParameters) -> np.ndarray:
    """Stages 5-6 up to the per-pixel visibility S (float32 (H, W)): masking, then the
    bands' sign(D) |D|^(beta/p) reconstructed through the pyramid.

    Written as ``|D|^(beta/p) = |dB|^beta (N^(2p) + M^2)^(-beta/(2p))`` with the
    sensitivity gain g taken out of the powers (dB and the maskers scale with it), which
    saves two of the six powers per band.
    """
    p, q, beta = float(params.mask_p), float(params.mask_q), float(params.beta)
    g = float(params.sensitivity)
    bank = signals.bank
    # maskers: the smaller band magnitude of the two images, averaged over 3x3 samples
    maskers = [cv2.blur(cv2.min(cv2.absdiff(r, 0.0), cv2.absdiff(t, 0.0)), (3, 3), borderType=cv2.BORDER_REFLECT)
               for r, t in zip(signals.refs, signals.tests)]
    by_level: dict[int, np.ndarray] = {}
    for band, m in zip(bank, maskers):
        if band.orientation >= 0:
            by_level[band.level] = m.copy() if band.level not in by_level else by_level[band.level] + m
    self_gain = float(params.mask_self * g**q)
    xo_ratio = float(params.mask_xo / params.mask_self)
    noises: dict[int, np.ndarray] = {}  # the orientations of a level share their nCSF map
    out = []
    for i, (band, r, t) in enumerate(zip(bank, signals.refs, signals.tests)):
        size = cv2.absdiff(t, r)
        floor = float(ROUNDING_FLOOR) * max(max(abs(v) for v in cv2.minMaxLoc(x)[:2]) for x in (r, t))
        size = cv2.threshold(size, floor, 0.0, cv2.THRESH_TOZERO)[1]
        # M / k_self = m^q + (k_xo / k_self) m_xo^q, in the gain-free units
        mask = cv2.pow(maskers[i], q)
        if band.orientation >= 0:
            other = cv2.threshold(cv2.subtract(by_level[band.level], maskers[i]), 0.0, 0.0, cv2.THRESH_TOZERO)[1]
            mask = cv2.scaleAdd(cv2.pow(other, q), xo_ratio, mask)
        csf = signals.csf[i]
        # the neural noise N = 1 / nCSF, as N^(2p)
        if np.isscalar(csf):
            noise = float(csf ** (-2 * p)) if csf > 0 else float("inf")
            total = cv2.multiply(mask, mask, scale=self_gain**2)
            total += np.float32(noise)
        else:
            if id(csf) not in noises:
                noises[id(csf)] = cv2.pow(cv2.max(csf, 1e-12), -2 * p)
            total = cv2.scaleAdd(cv2.multiply(mask, mask), self_gain**2, noises[id(csf)])
        d = cv2.multiply(cv2.pow(size, beta), cv2.pow(total, -beta / (2 * p)), scale=g**beta)
        out.append(np.copysign(d, t - r, out=d))
    visibility = np.abs(spyr.synthesise(out, signals.shape, max(band.level for band in bank)))
    border = signals.border
    return np.ascontiguousarray(visibility[border:border + height, border:border + width])


def visibility_map(ref_lum: np.ndarray, test_lum: np.ndarray, *, ppd: float, levels: int,
                   params: HdrVdpParameters) -> np.ndarray:
    """Per-pixel visibility S (float32, (H, W)) before spatial pooling."""
    return pooled_bands(band_signals(ref_lum, test_lum, ppd=ppd, levels=levels), *ref_lum.shape, params)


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
