"""Structural similarity: single-scale SSIM (Wang et al. 2004) and MS-SSIM (Wang et al. 2003).

The five local statistics of SSIM (two means, two variances, one covariance) are
Gaussian-weighted averages. They are computed here with OpenCV's separable filter in
float64 on the sum and difference images (four filterings instead of five), with
in-place arithmetic on reused buffers, in row strips that fit the CPU cache (OpenCV
spreads each filtering over the cores itself). float64 is needed because the variances come from differences of large
second moments (``E[x²] - E[x]²``); in float32 that cancellation costs about 1e-4 of
SSIM in flat regions, against the 1e-6 agreement with scikit-image promised here.
"""

from __future__ import annotations

import cv2
import numpy as np

from btfrig.iqm._validate import as_pair, channel_axis_for, data_range_for, require_min_size

# Wang, Simoncelli and Bovik 2003, table 1: the exponents of the five scales, fine to coarse.
MS_SSIM_WEIGHTS = (0.0448, 0.2856, 0.3001, 0.2363, 0.1333)


def gaussian_kernel(sigma: float, truncate: float) -> np.ndarray:
    """The 1-D sampled Gaussian with radius ``int(truncate * sigma + 0.5)``, summing to 1.

    Same taps as ``scipy.ndimage.gaussian_filter`` (and hence scikit-image): for
    sigma = 1.5, truncate = 3.5 this is Wang's 11-tap window.
    """
    if not (np.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be a positive finite number, got {sigma!r}")
    if not (np.isfinite(truncate) and truncate > 0):
        raise ValueError(f"truncate must be a positive finite number, got {truncate!r}")
    radius = int(truncate * sigma + 0.5)
    taps = np.arange(-radius, radius + 1, dtype=np.float64)
    kernel = np.exp(-0.5 * (taps / sigma) ** 2)
    return kernel / kernel.sum()


def _blur(kernel: np.ndarray, src: np.ndarray, dst: np.ndarray | None) -> np.ndarray:
    # BORDER_REFLECT (…cba|abc…) is scipy.ndimage's "reflect", which scikit-image uses.
    return cv2.sepFilter2D(src, cv2.CV_64F, kernel, kernel, dst=dst, borderType=cv2.BORDER_REFLECT)


def _ssim_maps(
    a: np.ndarray,
    b: np.ndarray,
    *,
    c1: float,
    c2: float,
    kernel: np.ndarray,
    keep: slice,
    out: np.ndarray,
    cs_out: np.ndarray | None,
) -> None:
    """SSIM (into `out`) and, if `cs_out` is given, contrast-structure maps of two 2-D planes.

    SSIM = (2 μx μy + C1)(2 σxy + C2) / ((μx² + μy² + C1)(σx² + σy² + C2)), and
    cs = (2 σxy + C2) / (σx² + σy² + C2). Computed through s = x + y and d = x - y,
    whose means and variances give every term with fewer passes over the data:
    4 μx μy = μs² - μd², 2 (μx² + μy²) = μs² + μd², and likewise 4 σxy = σs² - σd²,
    2 (σx² + σy²) = σs² + σd² (numerator and denominator are both doubled).

    Only rows `keep` of the planes are wanted (the others are the filters' halo), so
    everything after the filtering runs on those rows alone; `out` and `cs_out` have
    exactly that many rows.
    """
    s = cv2.add(a, b, dtype=cv2.CV_64F)
    d = cv2.subtract(a, b, dtype=cv2.CV_64F)
    s2 = cv2.multiply(s, s)
    d2 = cv2.multiply(d, d)
    mu_s = _blur(kernel, s, None)[keep]
    mu_d = _blur(kernel, d, None)[keep]
    e_s2 = _blur(kernel, s2, s)[keep]  # E[s²]; s's buffer is free from here on
    e_d2 = _blur(kernel, d2, d)[keep]  # E[d²]
    s2, d2 = s2[keep], d2[keep]  # scratch from here on
    cv2.multiply(mu_s, mu_s, dst=mu_s)  # μs²
    cv2.multiply(mu_d, mu_d, dst=mu_d)  # μd²
    lum_num = cv2.addWeighted(mu_s, 1.0, mu_d, -1.0, 2.0 * c1, dst=s2)  # 2 (2 μx μy + C1)
    lum_den = cv2.addWeighted(mu_s, 1.0, mu_d, 1.0, 2.0 * c1, dst=d2)  # 2 (μx² + μy² + C1)
    # 2 (2 σxy + C2) = E[s²] - E[d²] - (μs² - μd²) + 2 C2
    cs_num = cv2.addWeighted(e_s2, 1.0, e_d2, -1.0, 2.0 * (c1 + c2), dst=mu_s)
    cv2.subtract(cs_num, lum_num, dst=cs_num)
    # 2 (σx² + σy² + C2) = E[s²] + E[d²] - (μs² + μd²) + 2 C2
    cs_den = cv2.addWeighted(e_s2, 1.0, e_d2, 1.0, 2.0 * (c1 + c2), dst=mu_d)
    cv2.subtract(cs_den, lum_den, dst=cs_den)
    if cs_out is not None:
        cv2.divide(cs_num, cs_den, dst=cs_out)
    num = cv2.multiply(lum_num, cs_num, dst=lum_num)
    den = cv2.multiply(lum_den, cs_den, dst=lum_den)
    cv2.divide(num, den, dst=out)


STRIP_ROWS = 48  # output rows per strip; 32 to 64 measured fastest here (smaller: more halo, larger: cache misses)


def _ssim_maps_strips(
    a: np.ndarray, b: np.ndarray, *, c1: float, c2: float, kernel: np.ndarray, want_cs: bool
) -> tuple[np.ndarray, np.ndarray | None]:
    """The SSIM map (and the cs map) of two 2-D planes, computed in row strips.

    Each strip reads `radius` extra rows above and below, so its output rows see
    exactly the pixels they would on the whole image, and the true image borders are
    reflected as before: the result is bit-for-bit that of one whole-image pass. The
    strips keep the dozen float64 scratch buffers in cache. They run one after the
    other: OpenCV already threads each call, and a second layer of threads measured
    slower on a busy 2-core machine (more CPU time for the same work).
    """
    h = a.shape[0]
    radius = (kernel.size - 1) // 2
    ssim_map = np.empty(a.shape, np.float64)
    cs_map = np.empty(a.shape, np.float64) if want_cs else None

    def one_strip(r0: int) -> None:
        r1 = min(h, r0 + STRIP_ROWS)
        s0, s1 = max(0, r0 - radius), min(h, r1 + radius)
        _ssim_maps(
            a[s0:s1], b[s0:s1], c1=c1, c2=c2, kernel=kernel, keep=slice(r0 - s0, r1 - s0),
            out=ssim_map[r0:r1], cs_out=cs_map[r0:r1] if want_cs else None,
        )

    for r0 in range(0, h, STRIP_ROWS):
        one_strip(r0)
    return ssim_map, cs_map


def _crop_mean(image: np.ndarray, pad: int) -> float:
    """Mean over the interior, leaving out `pad` pixels each side (as scikit-image does)."""
    return float(image[pad : image.shape[0] - pad, pad : image.shape[1] - pad].mean(dtype=np.float64))


# Sample types OpenCV's arithmetic takes as they are; others (bool, 64-bit integers, …) go to float64.
_CV_DEPTHS = (np.uint8, np.int8, np.uint16, np.int16, np.int32, np.float32, np.float64)


def _cv_ready(plane: np.ndarray) -> np.ndarray:
    if plane.dtype.type in _CV_DEPTHS:
        return np.ascontiguousarray(plane)
    return np.ascontiguousarray(plane, dtype=np.float64)


def _channels(a: np.ndarray, b: np.ndarray, axis: int | None):
    """Yield matching 2-D planes of `a` and `b`, one per channel, in a type OpenCV takes."""
    if axis is None:
        yield _cv_ready(a), _cv_ready(b)
        return
    for c in range(a.shape[axis]):
        yield _cv_ready(np.take(a, c, axis=axis)), _cv_ready(np.take(b, c, axis=axis))


def _spatial_shape(a: np.ndarray, axis: int | None) -> np.ndarray:
    """One 2-D plane of `a` (for size checks)."""
    if axis is None:
        return a
    return np.take(a, 0, axis=axis)


def _constants(data_range: float, k1: float, k2: float) -> tuple[float, float]:
    for name, k in (("k1", k1), ("k2", k2)):
        if not (np.isfinite(k) and k > 0):
            raise ValueError(f"{name} must be a positive finite number, got {k!r}")
    return (k1 * data_range) ** 2, (k2 * data_range) ** 2


def ssim(
    reference,
    test,
    *,
    data_range: float | None = None,
    channel_axis: int | None = None,
    full: bool = False,
    sigma: float = 1.5,
    truncate: float = 3.5,
    k1: float = 0.01,
    k2: float = 0.03,
):
    """Structural similarity index (SSIM) of two images.

    Parameters
    ----------
    reference, test : array_like
        Images of the same shape: 2-D (H, W), or multichannel with `channel_axis`.
    data_range : float, optional
        The span of possible pixel values, L in C1 = (k1 L)², C2 = (k2 L)². Default:
        implied by an integer dtype (255 for uint8, 65535 for uint16); required for
        floating-point images.
    channel_axis : int, optional
        Axis of the channels of a multichannel image; SSIM is computed per channel and
        averaged. Default None: the images are single-channel 2-D arrays.
    full : bool, default False
        Also return the SSIM map (same shape as the input).
    sigma : float, default 1.5
        Standard deviation of the Gaussian window.
    truncate : float, default 3.5
        The window's radius in units of `sigma` (3.5 × 1.5 gives 11 taps).
    k1, k2 : float, default 0.01 and 0.03
        The stabilising constants of the luminance and contrast-structure terms.

    Returns
    -------
    mssim : float
        The mean of the SSIM map, leaving out a border of half a window on each side.
    ssim_map : ndarray, float64
        Only with ``full=True``: the local SSIM values.

    Raises
    ------
    ValueError
        If the shapes differ, the images are not numeric, hold NaN or inf, are smaller
        than the window, or `data_range` is missing for float images.

    Notes
    -----
    Z. Wang, A. C. Bovik, H. R. Sheikh and E. P. Simoncelli, "Image quality
    assessment: from error visibility to structural similarity", IEEE Trans. Image
    Processing 13(4):600-612, 2004. With the defaults this equals
    ``skimage.metrics.structural_similarity(reference, test, gaussian_weights=True,
    sigma=1.5, use_sample_covariance=False, data_range=...)`` to within 1e-12 (mean
    and map): the same window, the same "reflect" borders and the same crop of the
    mean. Unlike Wang's MATLAB ``ssim.m`` it does not first downsample large images.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> reference = rng.integers(0, 256, (64, 64)).astype(np.uint8)
    >>> def noisy(sigma):
    ...     return np.clip(reference + rng.normal(0, sigma, reference.shape), 0, 255).astype(np.uint8)
    >>> ssim(reference, reference)
    1.0
    >>> bool(ssim(reference, noisy(5)) > ssim(reference, noisy(25)))
    True
    """
    a, b = as_pair(reference, test)
    axis = channel_axis_for(a, channel_axis)
    peak = data_range_for(a, data_range)
    c1, c2 = _constants(peak, k1, k2)
    kernel = gaussian_kernel(sigma, truncate)
    require_min_size(_spatial_shape(a, axis), kernel.size, what=f"ssim's {kernel.size}-tap window")
    pad = (kernel.size - 1) // 2
    maps = [_ssim_maps_strips(x, y, c1=c1, c2=c2, kernel=kernel, want_cs=False)[0] for x, y in _channels(a, b, axis)]
    mssim = float(np.mean([_crop_mean(m, pad) for m in maps]))
    if not full:
        return mssim
    if axis is None:
        return mssim, maps[0]
    return mssim, np.stack(maps, axis=axis)


def ssim_components(
    reference,
    test,
    *,
    data_range: float | None = None,
    sigma: float = 1.5,
    truncate: float = 3.5,
    k1: float = 0.01,
    k2: float = 0.03,
) -> tuple[np.ndarray, np.ndarray]:
    """The luminance map l and the contrast-structure map cs of two 2-D images.

    SSIM = l · cs pointwise (Wang et al. 2004, eq. 6-9 with the usual C3 = C2 / 2, which
    merges contrast and structure into cs = (2 σxy + C2) / (σx² + σy² + C2)). MS-SSIM
    uses cs at every scale. Parameters are those of `ssim`; the images must be 2-D.
    """
    a, b = as_pair(reference, test)
    if a.ndim != 2:
        raise ValueError(f"ssim_components needs 2-D images, got shape {a.shape}")
    peak = data_range_for(a, data_range)
    c1, c2 = _constants(peak, k1, k2)
    kernel = gaussian_kernel(sigma, truncate)
    require_min_size(a, kernel.size, what=f"ssim's {kernel.size}-tap window")
    ssim_map, cs_map = _ssim_maps_strips(_cv_ready(a), _cv_ready(b), c1=c1, c2=c2, kernel=kernel, want_cs=True)
    return ssim_map / cs_map, cs_map


def downsample_2x2(image: np.ndarray) -> np.ndarray:
    """Halve a 2-D image by averaging 2×2 blocks.

    An odd last row or column is averaged with its mirror image (i.e. kept), as in
    Wang's ``msssim.m`` (a 2×2 box filter with symmetric borders, then every other
    sample); the result has ``ceil(H / 2) × ceil(W / 2)`` pixels.
    """
    h, w = image.shape
    if h % 2 or w % 2:
        image = np.pad(image, ((0, h % 2), (0, w % 2)), mode="edge")
    return 0.25 * (image[0::2, 0::2] + image[1::2, 0::2] + image[0::2, 1::2] + image[1::2, 1::2])


def ms_ssim(
    reference,
    test,
    *,
    data_range: float | None = None,
    channel_axis: int | None = None,
    weights: tuple[float, ...] = MS_SSIM_WEIGHTS,
    sigma: float = 1.5,
    truncate: float = 3.5,
    k1: float = 0.01,
    k2: float = 0.03,
) -> float:
    """Multi-scale structural similarity (MS-SSIM).

    Parameters
    ----------
    reference, test : array_like
        Images of the same shape: 2-D (H, W), or multichannel with `channel_axis`.
        Each side must keep at least a window's width (11 pixels) at the coarsest scale:
        161 pixels for the default 5 scales.
    data_range : float, optional
        As in `ssim`: implied by an integer dtype, required for float images.
    channel_axis : int, optional
        Axis of the channels; MS-SSIM is computed per channel and averaged.
    weights : tuple of float, default (0.0448, 0.2856, 0.3001, 0.2363, 0.1333)
        The exponents β_1 … β_M of the scales, fine to coarse; their number sets the
        number of scales M. The default is the published calibration.
    sigma, truncate, k1, k2 : float
        The window and constants of `ssim` (defaults 1.5, 3.5, 0.01, 0.03).

    Returns
    -------
    float
        ``mean(ssim)_M ** β_M × Π_{j<M} mean(cs)_j ** β_j``, where scale j + 1 is
        scale j averaged over 2×2 blocks and the means leave out a half-window border.

    Raises
    ------
    ValueError
        As `ssim`, and when the images are too small for the number of scales.

    Notes
    -----
    Z. Wang, E. P. Simoncelli and A. C. Bovik, "Multiscale structural similarity for
    image quality assessment", Proc. 37th Asilomar Conference on Signals, Systems and
    Computers, 2003. As in the authors' ``msssim.m``, the coarsest scale contributes
    the whole SSIM (luminance included) and the finer scales only contrast-structure.
    A negative mean cs (anti-correlated images) is clamped to 0 before the fractional
    power, which would otherwise be undefined.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> reference = rng.integers(0, 256, (256, 256)).astype(np.uint8)
    >>> round(ms_ssim(reference, reference), 6)
    1.0
    """
    a, b = as_pair(reference, test)
    peak = data_range_for(a, data_range)
    c1, c2 = _constants(peak, k1, k2)
    kernel = gaussian_kernel(sigma, truncate)
    weights = tuple(float(w) for w in weights)
    if not weights or any(not (np.isfinite(w) and w >= 0) for w in weights):
        raise ValueError(f"weights must be a non-empty sequence of non-negative numbers, got {weights!r}")
    axis = channel_axis_for(a, channel_axis)
    plane = _spatial_shape(a, axis)
    needed = kernel.size
    for _ in range(len(weights) - 1):
        needed = 2 * needed - 1  # the smallest side s with ceil(s / 2) == needed
    require_min_size(plane, needed, what=f"ms_ssim with {len(weights)} scales and a {kernel.size}-tap window")
    pad = (kernel.size - 1) // 2
    scores = []
    for x, y in _channels(a, b, axis):
        x, y = x.astype(np.float64), y.astype(np.float64)
        score = 1.0
        for scale, weight in enumerate(weights):
            last = scale == len(weights) - 1
            ssim_map, cs_map = _ssim_maps_strips(x, y, c1=c1, c2=c2, kernel=kernel, want_cs=not last)
            value = _crop_mean(ssim_map if last else cs_map, pad)
            score *= max(value, 0.0) ** weight
            if not last:
                x, y = downsample_2x2(x), downsample_2x2(y)
        scores.append(score)
    return float(np.mean(scores))
