"""HDR-VDP's steerable pyramid, built in the Fourier domain (for `hdrvdp`).

The real steerable pyramid of Simoncelli and Freeman (1995) with four orientations, the
geometry HDR-VDP-2/3 uses (Mantiuk et al. 2011): a non-oriented high band peaking at
Nyquist, `height` levels of oriented bands peaking at 0.25, 0.125, ... cycles/pixel,
and a low-pass base band. Radial profiles are the pyramid's raised cosines in log2
frequency, ``hi(x) = cos(pi/2 clip(x, -1, 0))`` and ``lo(x) = sin(pi/2 |clip(x, -1, 0)|)``
with x = log2 of the frequency over Nyquist; the angular profiles are the pyramid's odd
``alpha cos^3(theta - k pi/4)``. The squared gains of all bands sum to one at every
frequency (a tight frame), so the synthesis with the conjugate filters reconstructs.

Sampling follows the pyramid: the high band and the first oriented level at full
resolution, each further level at half the previous one, the base band at 1/2**height.
Each band is computed on the spectrum cropped to its sampling, so the whole analysis of
both images (packed as reference + i * test) costs about 1 + 1 + 4 * (1 + 1/4 + ...)
full-size inverse DFTs, and one synthesis one full-size inverse DFT.

Amplitudes are HDR-VDP's: in its pyramid each 2x2 subsampling doubles a band's
amplitude (the low-pass filter has DC gain 2) and it divides band b (counted from 1)
by 2**(b - 1), so every band but the high one carries half the contrast of the image's
own band (`BAND_GAIN`); `synthesise` undoes that factor as the pyramid's
reconstruction does.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import cv2
import numpy as np

# The spectrum plumbing is the one the Daly model's bank uses.
from .bands import crop_indices, crop_spectrum, forward_pair, multiply_real

ORIENTATIONS = 4
HIGH_GAIN, BAND_GAIN = 1.0, 0.5  # band amplitude / the image band's amplitude


@dataclass(frozen=True)
class PyramidBand:
    """One band: level (-1 high, 0.. oriented, `height` base), orientation, sampling, filter."""

    level: int
    orientation: int  # -1 for the high and base bands
    step: int
    gain: np.ndarray  # float32 (h, w) real profile on the cropped, unshifted spectrum grid
    odd: bool  # the filter is 1j * gain (oriented bands), else gain
    amplitude: float  # HIGH_GAIN or BAND_GAIN


def pyramid_height(ppd: float, shape: tuple[int, int]) -> int:
    """HDR-VDP's height: ceil(log2(ppd)) - 2, so the base band is at about 1 cycle/degree or
    below, and no more than the image size allows (a base band of >= 8 samples)."""
    by_frequency = int(math.ceil(math.log2(max(ppd, 8.0)))) - 2
    by_size = int(math.floor(math.log2(max(min(shape) / 8.0, 1.0))))
    return max(1, min(by_frequency, by_size))


def nominal_frequencies(height: int, ppd: float) -> tuple[float, ...]:
    """HDR-VDP's band frequencies in cycles/degree: ppd/2 for the high band, halved per band."""
    return tuple(ppd / 2.0 ** (b + 1) for b in range(height + 2))


def padded_shape(height: int, width: int, levels: int) -> tuple[int, int]:
    """Smallest DFT-friendly size >= (height, width) that the base band's step divides."""
    step = 2**levels
    return step * cv2.getOptimalDFTSize(-(-height // step)), step * cv2.getOptimalDFTSize(-(-width // step))


def _hi(x):
    return np.cos(0.5 * np.pi * np.clip(x, -1.0, 0.0))


def _lo(x):
    return np.abs(np.sin(0.5 * np.pi * np.clip(x, -1.0, 0.0)))


@functools.lru_cache(maxsize=8)
def filter_bank(height: int, width: int, levels: int) -> tuple[PyramidBand, ...]:
    """The pyramid's bands for a padded image of `height` x `width` (cached per shape)."""
    alpha = 1.0 / math.sqrt(ORIENTATIONS * math.comb(6, 3) / 4.0**3)  # sum_k cos^6 = 1.25
    bands = []
    for level in range(-1, levels + 1):
        step = 2 ** max(level, 0)
        rows = crop_indices(height, height // step)
        cols = crop_indices(width, width // step)
        fy = np.fft.fftfreq(height)[rows][:, None]
        fx = np.fft.fftfreq(width)[cols][None, :]
        with np.errstate(divide="ignore"):
            x = np.log2(np.maximum(np.hypot(fy, fx), 1e-12) / 0.5)  # 0 at Nyquist
        if level == -1:
            bands.append(PyramidBand(-1, -1, 1, _hi(x).astype(np.float32), False, HIGH_GAIN))
            continue
        chain = _lo(x)  # the pyramid's first low-pass, then one per level above
        for i in range(min(level, levels)):
            chain = chain * _lo(x + i + 1)
        if level == levels:
            bands.append(PyramidBand(level, -1, step, chain.astype(np.float32), False, BAND_GAIN))
            continue
        radial = chain * _hi(x + level + 1)
        # the crop's Nyquist row/column has no conjugate partner: an odd filter there
        # would not give a real band (the band holds almost nothing there)
        if len(rows) % 2 == 0:
            radial[len(rows) // 2, :] = 0.0
        if len(cols) % 2 == 0:
            radial[:, len(cols) // 2] = 0.0
        theta = np.arctan2(fy, fx)
        for k in range(ORIENTATIONS):
            angular = alpha * np.cos(theta - k * math.pi / ORIENTATIONS) ** 3
            bands.append(PyramidBand(level, k, step, (radial * angular).astype(np.float32), True, BAND_GAIN))
    return tuple(bands)


def analyse_pair(spectrum: np.ndarray, bank: tuple[PyramidBand, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
    """Both packed images' band signals (reference, test) for each band of `bank`."""
    height, width = spectrum.shape[:2]
    crops: dict[int, np.ndarray] = {}
    out = []
    for band in bank:
        if band.step not in crops:
            crops[band.step] = crop_spectrum(spectrum, band.step)
        crop = crops[band.step]
        signal = cv2.dft(multiply_real(crop, band.gain), flags=cv2.DFT_INVERSE | cv2.DFT_SCALE)
        # DFT_SCALE divided by the crop's size; amplitudes are those of the full image
        factor = band.amplitude * crop.shape[0] * crop.shape[1] / (height * width)
        real, imag = cv2.split(signal)  # contiguous: every later step reads them
        if band.odd:
            # idft(X 1j g) = 1j idft(X g): the reference's band is -Im, the test's Re
            out.append((cv2.multiply(imag, -factor), cv2.multiply(real, factor)))
        else:
            out.append((cv2.multiply(real, factor), cv2.multiply(imag, factor)))
    return out


def add_cropped(total: np.ndarray, crop: np.ndarray) -> None:
    """total += crop, the cropped spectrum placed at its frequencies (four corner blocks)."""
    if crop.shape == total.shape:
        cv2.add(total, crop, dst=total)
        return
    height, width = total.shape[:2]
    h, w = crop.shape[:2]
    top, left = (h + 1) // 2, (w + 1) // 2
    for rows, src_rows in ((slice(0, top), slice(0, top)), (slice(height - (h - top), height), slice(top, h))):
        for cols, src_cols in ((slice(0, left), slice(0, left)), (slice(width - (w - left), width), slice(left, w))):
            total[rows, cols] += crop[src_rows, src_cols]


def synthesise(maps: list[np.ndarray], shape: tuple[int, int], levels: int) -> np.ndarray:
    """The pyramid's reconstruction of real per-band maps (float32 (H, W)), one map per
    band of ``filter_bank(*shape, levels)``.

    Two maps of one size share a complex DFT (a + i b); their contributions are gathered
    into one spectrum Q with Re(idft(Q)) the sum of all bands, so one full-size inverse
    DFT does the whole reconstruction.
    """
    height, width = shape
    total = np.zeros((height, width, 2), np.float32)
    pending: list[tuple[np.ndarray, int]] = []  # (map, band index)

    def flush():
        first, second = pending[0][0], pending[1][0] if len(pending) > 1 else None
        packed = cv2.merge([first, second if second is not None else np.zeros_like(first)])
        spectrum = cv2.dft(packed, flags=cv2.DFT_COMPLEX_OUTPUT)
        product = cv2.mulSpectrums(spectrum, _synthesis_gain(shape, levels, tuple(i for _, i in pending)), 0)
        add_cropped(total, product)
        pending.clear()

    bank = filter_bank(height, width, levels)
    for index, (values, band) in enumerate(zip(maps, bank)):
        if pending and (bank[pending[0][1]].step != band.step or len(pending) == 2):
            flush()
        pending.append((np.asarray(values, np.float32), index))
    if pending:
        flush()
    return cv2.dft(total, flags=cv2.DFT_INVERSE | cv2.DFT_SCALE)[:, :, 0]


@functools.lru_cache(maxsize=32)  # about 8 per image shape
def _synthesis_gain(shape: tuple[int, int], levels: int, indices: tuple[int, ...]) -> np.ndarray:
    """The complex gain that one packed DFT of the maps of bands `indices` (one or two of
    one size, a + i b) is multiplied by before it joins the full spectrum.

    Re(idft(Z H1)) is band 1's part and Im(idft(Z H2)) = Re(idft(-1j Z H2)) band 2's, so
    the gain is H1 - 1j H2, with each H the conjugate filter divided by the band's
    amplitude factor and scaled from the band's sampling to the full image's.
    """
    height, width = shape
    bank = filter_bank(height, width, levels)
    gain = None
    for position, index in enumerate(indices):
        band = bank[index]
        h = band.gain.astype(np.complex64) * np.complex64(-1j if band.odd else 1.0)
        h *= np.float32(band.step * band.step / band.amplitude)
        if position == 1:
            h *= np.complex64(-1j)
        gain = h if gain is None else gain + h
    out = np.ascontiguousarray(gain.view(np.float32).reshape(*gain.shape, 2))
    out.setflags(write=False)
    return out

