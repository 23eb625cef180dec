"""Complex wavelet structural similarity (CW-SSIM), Wang and Simoncelli 2005.

Small translations, rotations and scalings change the phase of complex wavelet
coefficients smoothly and consistently across a neighbourhood, and leave their
magnitudes nearly unchanged. CW-SSIM compares neighbourhoods of coefficients by
``|Σ c1 c2*|`` (insensitive to a common phase shift) against their energies, so it
forgives such non-structural distortions that SSIM punishes.
"""

from __future__ import annotations

import cv2
import numpy as np

from btfrig.iqm._parallel import parallel_map
from btfrig.iqm._validate import as_pair, channel_axis_for, data_range_for
from btfrig.iqm.steerable import ComplexSteerablePyramid

WINDOW = 7  # the 7×7 neighbourhood of Wang & Simoncelli and of Sampat et al.


STRIP_ROWS = 64  # rows per strip: a strip's working set stays in the CPU's L2 cache


# The 7×7 window mean as a separable float32 filter: OpenCV's boxFilter accumulates
# float32 input in float64 and is about twice as slow, for no accuracy needed here.
_WINDOW_TAPS = np.full(WINDOW, 1.0 / WINDOW, np.float32)


def _window_mean(image: np.ndarray) -> np.ndarray:
    return cv2.sepFilter2D(image, -1, _WINDOW_TAPS, _WINDOW_TAPS, borderType=cv2.BORDER_REFLECT)


def _strip_index_map(f1: np.ndarray, f2: np.ndarray, k: float) -> np.ndarray:
    """The CW-SSIM index of 7×7 windows on a strip of two bands held as (h, w, 2) float32."""
    cross = cv2.mulSpectrums(f1, f2, 0, conjB=True)  # c1 · conj(c2), as (re, im)
    energy = cv2.multiply(f1, f1)
    cv2.accumulateSquare(f2, energy)  # (re1² + re2², im1² + im2²)
    cross = _window_mean(cross)
    energy = _window_mean(energy)
    numerator = 2.0 * np.abs(cross.view(np.complex64)[..., 0]) + k
    denominator = energy[..., 0] + energy[..., 1] + k
    return numerator / denominator


def _band_index_map(c1: np.ndarray, c2: np.ndarray, k: float) -> np.ndarray:
    """(2 |mean(c1 c2*)| + K) / (mean |c1|² + mean |c2|² + K) over 7×7 windows, full band size.

    Computed strip by strip; each strip carries a 3-row halo so its windows see the same
    pixels as on the whole band (borders: reflected, as scipy's default).
    """
    f1 = c1.view(np.float32).reshape(*c1.shape, 2)
    f2 = c2.view(np.float32).reshape(*c2.shape, 2)
    h = c1.shape[0]
    half = WINDOW // 2
    out = np.empty(c1.shape, np.float32)
    for r0 in range(0, h, STRIP_ROWS):
        r1 = min(h, r0 + STRIP_ROWS)
        s0, s1 = max(0, r0 - half), min(h, r1 + half)
        strip = _strip_index_map(f1[s0:s1], f2[s0:s1], k)
        out[r0:r1] = strip[r0 - s0 : r1 - s0]
    return out


def _plane_cw_ssim(
    x: np.ndarray, y: np.ndarray, pyramid: ComplexSteerablePyramid, k: float, want_map: bool
) -> tuple[float, np.ndarray | None]:
    half = WINDOW // 2
    spectra = parallel_map(pyramid.spectrum, (x, y))
    locals_ = [
        (pyramid.level_spectrum(spectra[0], i), pyramid.level_spectrum(spectra[1], i)) for i in range(pyramid.levels)
    ]

    def one_band(task: tuple[int, int]) -> tuple[float, np.ndarray | None]:
        level, orientation = task
        c1 = pyramid.band(locals_[level][0], level, orientation)
        c2 = pyramid.band(locals_[level][1], level, orientation)
        index = _band_index_map(c1, c2, k)
        # Only windows wholly inside the band count towards the score (MATLAB's 'valid').
        mean = float(index[half:-half, half:-half].mean(dtype=np.float64))
        if not want_map:
            return mean, None
        return mean, cv2.resize(index, (pyramid.shape[1], pyramid.shape[0]), interpolation=cv2.INTER_LINEAR)

    tasks = [(i, b) for i in range(pyramid.levels) for b in range(pyramid.orientations)]
    results = parallel_map(one_band, tasks)
    score = float(np.mean([mean for mean, _ in results]))
    if not want_map:
        return score, None
    total_map = np.zeros(pyramid.shape, np.float32)
    for _, band_map in results:
        total_map += band_map
    return score, total_map / len(results)


def cw_ssim(
    reference,
    test,
    *,
    data_range: float | None = None,
    channel_axis: int | None = None,
    levels: int = 4,
    orientations: int = 4,
    k: float = 0.01,
    full: bool = False,
):
    """Complex wavelet structural similarity (CW-SSIM) of two images.

    Parameters
    ----------
    reference, test : array_like
        Images of the same shape: 2-D (H, W), or multichannel with `channel_axis`.
        Each side needs at least ``2 ** (levels + 2)`` pixels (64 for 4 levels), so
        the coarsest bands keep at least 8 pixels, more than one 7×7 window.
    data_range : float, optional
        The span of possible pixel values L, which scales the stabilising constant.
        Default: implied by an integer dtype; required for floating-point images.
    channel_axis : int, optional
        Axis of the channels; CW-SSIM is computed per channel and averaged.
    levels : int, default 4
        Band-pass levels of the complex steerable pyramid.
    orientations : int, default 4
        Orientations per level.
    k : float, default 0.01
        The stabilising constant is ``K = (k L)²``, compared with window means of
        squared coefficient magnitudes; it keeps flat regions (no energy in either
        image) at 1 instead of 0/0.
    full : bool, default False
        Also return a map: the band index maps, each upsampled to the image size
        (bilinear), averaged over all bands. It is a picture of where the images
        differ; the score is computed from the bands themselves.

    Returns
    -------
    float
        The mean over all ``levels × orientations`` oriented bands of the band's mean
        index ``(2 |Σ c1 c2*| + K) / (Σ |c1|² + Σ |c2|² + K)`` over 7×7 windows lying
        wholly in the band (the high- and low-pass residuals are not used). 1 means
        identical up to local phase shifts.
    cw_ssim_map : ndarray, float32 (H, W)
        Only with ``full=True``.

    Raises
    ------
    ValueError
        If the shapes differ, the images are not numeric or hold NaN or inf, are too
        small for the pyramid, or `data_range` is missing for float images.

    Notes
    -----
    Z. Wang and E. P. Simoncelli, "Translation insensitive image similarity in complex
    wavelet domain", Proc. IEEE ICASSP 2005, vol. II, pp. 573-576; M. P. Sampat,
    Z. Wang, S. Gupta, A. C. Bovik and M. K. Markey, "Complex wavelet structural
    similarity: a new image similarity index", IEEE Trans. Image Processing 18(11),
    2009. The pyramid is `btfrig.iqm.steerable.ComplexSteerablePyramid`, the transform
    of pyrtools' ``SteerablePyramidFreq(height=levels, order=orientations - 1,
    is_complex=True)`` (agreeing with it to about 1e-5 relative), built once per image
    size. Sampat et al. pool only the coarsest level with a Gaussian weighting; here,
    as in Wang & Simoncelli's description, every band counts equally.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> reference = rng.integers(0, 256, (128, 128)).astype(np.uint8)
    >>> round(cw_ssim(reference, reference), 6)
    1.0
    >>> shifted = np.roll(reference, 1, axis=1)  # CW-SSIM tolerates small shifts better than SSIM
    >>> from btfrig.iqm import ssim
    >>> bool(cw_ssim(reference, shifted) > ssim(reference, shifted))
    True
    """
    a, b = as_pair(reference, test)
    peak = data_range_for(a, data_range)
    if not (np.isfinite(k) and k > 0):
        raise ValueError(f"k must be a positive finite number, got {k!r}")
    axis = channel_axis_for(a, channel_axis)
    if axis is None:
        planes = [(a, b)]
    else:
        planes = [(np.take(a, c, axis=axis), np.take(b, c, axis=axis)) for c in range(a.shape[axis])]
    shape = planes[0][0].shape
    pyramid = ComplexSteerablePyramid.for_shape(shape, levels=levels, orientations=orientations)
    constant = (k * peak) ** 2
    results = [_plane_cw_ssim(x, y, pyramid, constant, full) for x, y in planes]
    score = float(np.mean([r[0] for r in results]))
    if not full:
        return score
    if axis is None:
        return score, results[0][1]
    return score, np.stack([r[1] for r in results], axis=axis)
