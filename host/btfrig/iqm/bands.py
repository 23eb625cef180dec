"""Multi-scale oriented decomposition in the frequency domain (for `vdp`).

One octave per scale and four (or more) orientations, like Daly's cortex transform
(Daly 1993) and the steerable pyramid of Simoncelli and Freeman (1995) that HDR-VDP-2
uses (Mantiuk et al. 2011). Radial profiles are raised cosines in log2 frequency and the
angular profiles are |cos|^(K-1) over K orientations, so the squared gains of all bands
sum to one at every frequency: nothing is lost or counted twice.

Scale s (0 = finest) peaks at 0.25 / 2**s cycles/pixel and reaches up to 0.5 / 2**s, so
it is computed on a spectrum cropped to that band limit, i.e. at 1 / 2**s of the
resolution. As in the steerable pyramid (whose high-pass residue also starts at a
quarter of the sampling rate), scale 0 is a non-oriented high-pass: flat above 0.25
cycles/pixel, up to Nyquist and into the corners. The coarsest band is the non-oriented
low-pass residue. The whole decomposition costs about 2.3 full-size inverse DFTs.

Both images travel through one complex FFT (reference + i * test): all filters are real
and even, so the real and imaginary parts of each inverse transform are the two images'
band signals.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True)
class Band:
    """One band: scale, orientation index (-1 for the low-pass residue) and its sampling."""

    scale: int
    orientation: int
    step: int  # the band is sampled every `step` pixels of the (padded) image
    centre: float  # peak frequency in cycles per pixel of the full-resolution image
    rows: np.ndarray  # indices of the full spectrum's rows kept for this band
    cols: np.ndarray
    gain: np.ndarray  # float32 filter on the cropped spectrum grid (radial * angular)


def band_step(scale: int) -> int:
    """Sampling step of the bands at `scale`: each octave down halves the resolution."""
    return 2**scale


def band_centre(scale: int) -> float:
    """Peak frequency of `scale` in cycles per pixel of the full-resolution image."""
    return 0.25 / 2**scale


def padded_shape(height: int, width: int, levels: int) -> tuple[int, int]:
    """Smallest DFT-friendly size >= (height, width) that every band step divides."""
    step = band_step(levels)
    return (
        step * cv2.getOptimalDFTSize(-(-height // step)),
        step * cv2.getOptimalDFTSize(-(-width // step)),
    )


def crop_indices(full: int, kept: int) -> np.ndarray:
    """Unshifted-spectrum indices of the `kept` lowest frequencies of a `full`-point DFT."""
    positive = (kept + 1) // 2  # DC and the positive frequencies (and Nyquist when even)
    return np.r_[0:positive, full - (kept - positive):full].astype(np.intp)


def _radial(freq: np.ndarray, scale: int, levels: int) -> np.ndarray:
    """Raised-cosine radial profile (log2 frequency) of `scale`; `levels` is the residue."""
    centre = band_centre(scale)
    with np.errstate(divide="ignore"):
        octaves = np.log2(np.maximum(freq, 1e-12) / centre)
    profile = np.where(np.abs(octaves) < 1.0, np.cos(0.5 * math.pi * octaves), 0.0)
    if scale == 0:
        profile = np.where(octaves >= 0.0, 1.0, profile)  # everything above the top peak
    if scale == levels:
        profile = np.where(octaves <= 0.0, 1.0, profile)  # the low-pass residue, DC included
    return profile


def _angular(fy: np.ndarray, fx: np.ndarray, orientation: int, orientations: int) -> np.ndarray:
    """|cos|^(K-1) angular profile, normalised so the K squared profiles sum to one."""
    theta = np.arctan2(fy, fx)
    power = orientations - 1
    # sum_k cos^(2n)(t - k pi / K) = K * C(2n, n) / 4**n for K > n (constant in t)
    norm = math.sqrt(orientations * math.comb(2 * power, power) / 4.0**power)
    return np.abs(np.cos(theta - orientation * math.pi / orientations)) ** power / norm


@functools.lru_cache(maxsize=8)
def filter_bank(height: int, width: int, levels: int, orientations: int) -> tuple[Band, ...]:
    """The bands for a padded image of `height` x `width` (cached: it depends on shape only)."""
    bands = []
    for scale in range(levels + 1):
        step = band_step(scale)
        rows = crop_indices(height, height // step) if step > 1 else np.arange(height)
        cols = crop_indices(width, width // step) if step > 1 else np.arange(width)
        fy = np.fft.fftfreq(height)[rows][:, None]
        fx = np.fft.fftfreq(width)[cols][None, :]
        freq = np.hypot(fy, fx)
        radial = _radial(freq, scale, levels)
        # The crop's Nyquist row/column has no conjugate partner; oriented gains there would
        # break the real/imaginary packing, and bands carry (almost) nothing there anyway.
        if len(rows) % 2 == 0:
            radial[len(rows) // 2, :] = 0.0
        if len(cols) % 2 == 0:
            radial[:, len(cols) // 2] = 0.0
        centre = band_centre(scale)
        if scale in (0, levels):
            bands.append(Band(scale, -1, step, centre, rows, cols, radial.astype(np.float32)))
            continue
        for k in range(orientations):
            gain = (radial * _angular(fy, fx, k, orientations)).astype(np.float32)
            bands.append(Band(scale, k, step, centre, rows, cols, gain))
    return tuple(bands)


@functools.lru_cache(maxsize=8)
def summation_correction(height: int, width: int, levels: int, orientations: int, beta: float) -> np.ndarray:
    """g(f) = (sum_b |H_b(f)|**beta) ** (-1/beta) on the full spectrum grid.

    Probability summation adds the bands' responses to the power beta. A grating whose
    frequency falls between two bands splits its energy between them and, for beta > 2,
    would look weaker than one at a band's peak. Multiplying the CSF by g makes the summed
    response of any sinusoid equal to its CSF-weighted contrast, whatever its frequency
    and orientation: the calibration that a grating at the CSF threshold is detected with
    P = 0.5.
    """
    total = np.zeros((height, width), dtype=np.float32)
    for band in filter_bank(height, width, levels, orientations):
        powered = np.power(band.gain, np.float32(beta))
        if band.step == 1:
            total += powered
        else:
            total[np.ix_(band.rows, band.cols)] += powered
    with np.errstate(divide="ignore"):
        correction = np.where(total > 0, np.power(total, np.float32(-1.0 / beta)), 0.0)
    return correction.astype(np.float32)


@functools.lru_cache(maxsize=8)
def spatial_frequency(height: int, width: int) -> np.ndarray:
    """|f| in cycles per pixel on the unshifted spectrum grid (cached, read-only)."""
    fy = np.fft.fftfreq(height).astype(np.float32)[:, None]
    fx = np.fft.fftfreq(width).astype(np.float32)[None, :]
    grid = np.sqrt(fy * fy + fx * fx)
    grid.setflags(write=False)
    return grid


def forward_pair(reference: np.ndarray, test: np.ndarray) -> np.ndarray:
    """Spectrum of reference + i * test, (H, W, 2) float32 as cv2.dft lays it out."""
    packed = cv2.merge([reference.astype(np.float32, copy=False), test.astype(np.float32, copy=False)])
    return cv2.dft(packed, flags=cv2.DFT_COMPLEX_OUTPUT)


def multiply_real(spectrum: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """(H, W, 2) complex spectrum times a real (H, W) filter, as one complex64 product."""
    product = spectrum.view(np.complex64)[:, :, 0] * gain
    return product.view(np.float32).reshape(spectrum.shape)


def crop_spectrum(spectrum: np.ndarray, step: int) -> np.ndarray:
    """The lowest 1/step of the frequencies in each axis (the rows/cols of a band's crop)."""
    if step == 1:
        return spectrum
    height, width = spectrum.shape[:2]
    kept_h, kept_w = height // step, width // step
    pos_h, pos_w = (kept_h + 1) // 2, (kept_w + 1) // 2
    rows = np.concatenate([spectrum[:pos_h], spectrum[height - (kept_h - pos_h):]], axis=0)
    return np.concatenate([rows[:, :pos_w], rows[:, width - (kept_w - pos_w):]], axis=1)


def band_pair(crop: np.ndarray, band: Band, full_shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """The band signals of both packed images, sampled every `band.step` pixels.

    `crop` is the (already CSF-weighted) spectrum cropped to the band's step.
    """
    height, width = full_shape
    out = cv2.dft(multiply_real(crop, band.gain), flags=cv2.DFT_INVERSE | cv2.DFT_SCALE)
    scale = np.float32(crop.shape[0] * crop.shape[1] / (height * width))
    if scale != 1:
        out *= scale
    return out[:, :, 0], out[:, :, 1]


def upsample2(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Bilinear 2x upsampling where coarse sample i sits on fine sample 2i."""
    matrix = np.float32([[0.5, 0, 0], [0, 0.5, 0]])
    return cv2.warpAffine(image, matrix, (shape[1], shape[0]), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                          borderMode=cv2.BORDER_REPLICATE)
