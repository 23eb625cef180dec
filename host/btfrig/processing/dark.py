"""Dark frames: a master dark, its entropy-minimising scale, and a hot-pixel map.

Dark current adds charge to every photosite in proportion to the exposure time, at a
rate that roughly doubles every few degrees of sensor temperature; a few photosites
(hot pixels) collect far more than the rest. A master dark, the mean of several frames
shot with the lens capped, records that pattern for one exposure and temperature. A
frame shot longer or warmer than the dark carries the same pattern scaled by an unknown
factor K (thesis eq. 5.2: Q = Q_light + K·Q_noise + Q_other).

M. Goesele, W. Heidrich and H.-P. Seidel, "Entropy-based dark frame subtraction",
Proc. PICS 2001, observed that the pattern is information the scene does not have:
under- or over-subtracting it leaves a copy (positive or negative) in the image, which
raises the image's entropy. So K is the factor that minimises the entropy of
``target − K·dark``. `entropy_dark_scale` finds it; `subtract_dark` applies it.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from .errors import ProcessingError


@dataclass(frozen=True)
class MasterDark:
    """The mean of dark frames, and what it was made from.

    Attributes
    ----------
    data : (H, W) float32
        Mean dark signal in DN above black.
    hot : (H, W) bool
        Hot pixels (see `hot_pixel_map`).
    exposure_s : float
        Exposure of the frames it was made from.
    frames : int
        How many frames were averaged.
    """

    data: np.ndarray
    hot: np.ndarray
    exposure_s: float
    frames: int

    @functools.cached_property
    def pattern(self) -> tuple[np.ndarray, float]:
        """`dark_pattern` of the master, computed once (three medians of the full frame)."""
        return dark_pattern(self.data)


def master_dark(frames, *, exposure_s: float, hot_sigma: float = 8.0) -> MasterDark:
    """Average dark frames (mosaics in DN above black) into a master dark.

    Parameters
    ----------
    frames : sequence of (H, W) arrays
        Dark frames of one exposure, lens capped.
    exposure_s : float, keyword-only
    hot_sigma : float, keyword-only
        Threshold of `hot_pixel_map`, in robust standard deviations of the read noise.

    Raises
    ------
    ProcessingError
        No frames, or frames of different sizes.
    """
    frames = list(frames)
    if not frames:
        raise ProcessingError("master dark: no dark frames given")
    shape = frames[0].shape
    total = np.zeros(shape, np.float64)
    for k, f in enumerate(frames):
        if f.shape != shape:
            raise ProcessingError(f"master dark: frame {k} is {f.shape}, frame 0 is {shape}")
        total += f
    mean = (total / len(frames)).astype(np.float32)
    return MasterDark(mean, hot_pixel_map(mean, sigma=hot_sigma), float(exposure_s), len(frames))


def hot_pixel_map(dark: np.ndarray, *, sigma: float = 8.0) -> np.ndarray:
    """Photosites whose dark signal stands out: above median + `sigma` robust deviations.

    The spread is the median absolute deviation × 1.4826 (the Gaussian-consistent
    scale), so the read noise, not the hot pixels themselves, sets it.
    """
    med = float(np.median(dark))
    mad = float(np.median(np.abs(dark - med))) * 1.4826
    return dark > med + sigma * max(mad, 1e-6)


def image_entropy(image: np.ndarray, *, bin_dn: float = 1.0) -> float:
    """Shannon entropy (bits) of the histogram of `image` in bins of `bin_dn`."""
    q = np.floor(np.asarray(image, np.float64).ravel() / bin_dn).astype(np.int64)
    q -= q.min()
    counts = np.bincount(q)
    p = counts[counts > 0] / q.size
    return float(-(p * np.log2(p)).sum())


def dark_pattern(master: np.ndarray, *, sigma: float = 5.0) -> tuple[np.ndarray, float]:
    """Split a master dark into its significant pattern and a uniform level.

    Returns ``(pattern, level)``: ``pattern`` is ``master − level`` where the master
    stands above its read noise by `sigma` robust deviations, 0 elsewhere; ``level`` is
    the median. Subtracting the raw master K-fold would add its own read noise K-fold to
    every photosite; the pattern carries only what is really there.
    """
    level = float(np.median(master))
    pattern = np.where(hot_pixel_map(master, sigma=sigma), master - level, 0.0).astype(np.float32)
    return pattern, level


def _same_colour_highpass(a: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """`a` minus the mean of its four same-colour neighbours (two photosites away), at `rows`."""
    h, w = a.shape
    up = a[np.clip(rows - 2, 0, h - 1)]
    down = a[np.clip(rows + 2, 0, h - 1)]
    mid = a[rows]
    left = np.concatenate([mid[:, 2:4], mid[:, :-2]], axis=1)
    right = np.concatenate([mid[:, 2:], mid[:, -4:-2]], axis=1)
    return mid - 0.25 * (up + down + left + right)


def entropy_dark_scale(
    target: np.ndarray,
    dark: np.ndarray,
    *,
    k_max: float = 16.0,
    tolerance: float = 0.01,
    max_rows: int = 1024,
) -> float:
    """The K in [0, k_max] minimising the entropy of ``target − K·dark`` (Goesele et al. 2001).

    Parameters
    ----------
    target : (H, W) array
        A mosaic in DN above black.
    dark : (H, W) array
        The dark pattern to scale (`dark_pattern` of a master dark): zero except where
        the sensor has real dark signal.
    k_max : float, keyword-only
        Largest scale searched (16 covers 4× the exposure at +12 °C).
    tolerance : float, keyword-only
        The search stops when the bracket is narrower than this.
    max_rows : int, keyword-only
        Evaluate on about this many rows, evenly spaced (the histogram keeps its shape).

    Returns
    -------
    float

    Notes
    -----
    The entropy is taken of the image's same-colour high-pass (each photosite minus
    its four same-colour neighbours): the scene's own gradients are gone from the
    histogram, so a residue of the dark pattern, positive or negative, stands out as
    tails, and the minimum is deep. Only photosites where the high-passed pattern is
    non-zero change with K, so the histogram of all the others is counted once and each
    trial K adds just those few. A scan on a log grid brackets the minimum and a
    golden-section search narrows it.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> pattern = np.where(rng.random((400, 400)) < 0.002, 200.0, 0.0)
    >>> scene = rng.normal(500, 5, (400, 400))
    >>> round(entropy_dark_scale(scene + 2.5 * pattern, pattern), 1)
    2.5
    """
    if target.shape != dark.shape:
        raise ProcessingError(f"dark scale: target {target.shape} and dark {dark.shape} differ in size")
    h, w = target.shape
    rows = np.unique(np.linspace(0, h - 1, min(h, max_rows)).round().astype(int))
    # The high-passes are built a block of rows at a time: on a 24 MP frame the
    # whole-array intermediates were some 190 MB.
    t = np.empty((len(rows), w), np.float32)
    d = np.empty((len(rows), w), np.float32)
    block = 64
    for b in range(0, len(rows), block):
        t[b:b + block] = _same_colour_highpass(np.asarray(target), rows[b:b + block])
        d[b:b + block] = _same_colour_highpass(np.asarray(dark), rows[b:b + block])
    moving = d != 0
    if not moving.any():
        return 1.0  # no pattern to scale: any K gives the same image
    ts, ds = t[moving].astype(np.float64), d[moving].astype(np.float64)
    fixed_lo = min((float(t[b:b + block][~moving[b:b + block]].min(initial=0.0)) for b in range(0, len(rows), block)))
    fixed_hi = max((float(t[b:b + block][~moving[b:b + block]].max(initial=0.0)) for b in range(0, len(rows), block)))
    lo = min(int(np.floor(fixed_lo)), int(np.floor(np.min(ts - k_max * np.maximum(ds, 0))) - 1), int(np.floor(ts.min())) - 1)
    hi = max(int(np.floor(fixed_hi)), int(np.ceil(np.max(ts - k_max * np.minimum(ds, 0)))) + 1, int(np.ceil(ts.max())) + 1)
    base = np.zeros(hi - lo + 1, np.float64)
    for b in range(0, len(rows), block):
        static = np.floor(t[b:b + block][~moving[b:b + block]]).astype(np.int64) - lo
        base += np.bincount(static, minlength=base.size)
    del t, d
    total = base.sum() + ts.size

    def entropy(k: float) -> float:
        counts = base + np.bincount(np.floor(ts - k * ds).astype(np.int64) - lo, minlength=base.size)
        p = counts[counts > 0] / total
        return float(-(p * np.log2(p)).sum())

    grid = np.concatenate([[0.0], np.geomspace(0.05, k_max, 32)])
    values = [entropy(k) for k in grid]
    i = int(np.argmin(values))
    lo_k, hi_k = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    g = (np.sqrt(5) - 1) / 2
    a, b = hi_k - g * (hi_k - lo_k), lo_k + g * (hi_k - lo_k)
    fa, fb = entropy(a), entropy(b)
    while hi_k - lo_k > tolerance:
        if fa < fb:
            hi_k, b, fb = b, a, fa
            a = hi_k - g * (hi_k - lo_k)
            fa = entropy(a)
        else:
            lo_k, a, fa = a, b, fb
            b = lo_k + g * (hi_k - lo_k)
            fb = entropy(b)
    return float((lo_k + hi_k) / 2)


def subtract_dark(target: np.ndarray, dark: MasterDark, *, k: float | None = None) -> tuple[np.ndarray, float]:
    """``target − K·dark``, K from `entropy_dark_scale` unless given; returns (cleaned, K).

    The master is split by `dark_pattern`: its pattern is scaled by K, its uniform
    level too (dark current is one process), so the read noise the master carries is
    not added to the image.

    Examples
    --------
    >>> rng = np.random.default_rng(1)
    >>> hot = rng.random((300, 300)) < 0.002
    >>> darks = [np.where(hot, 150.0, 0.2) + rng.normal(0, 2, (300, 300)) for _ in range(4)]
    >>> master = master_dark(darks, exposure_s=1.0)
    >>> frame = rng.normal(800, 6, (300, 300)) + 3 * np.where(hot, 150.0, 0.2)
    >>> cleaned, k = subtract_dark(frame, master)
    >>> round(k, 1), bool(abs(cleaned[hot].mean() - 800) < 10)
    (3.0, True)
    """
    pattern, level = dark.pattern
    if k is None:
        k = entropy_dark_scale(target, pattern)
    return target - np.float32(k) * (pattern + np.float32(level)), float(k)


def repair_hot_pixels(mosaic: np.ndarray, hot: np.ndarray) -> np.ndarray:
    """Replace hot photosites by the mean of their same-colour neighbours (two photosites away).

    Dark subtraction removes a hot pixel's mean, but not its extra shot noise; on the
    hottest photosites that noise alone is larger than the scene's signal.
    """
    out = mosaic.copy()
    ys, xs = np.nonzero(hot)
    if ys.size == 0:
        return out
    h, w = mosaic.shape
    acc = np.zeros(ys.size, np.float64)
    n = np.zeros(ys.size, np.float64)
    for dy, dx in ((-2, 0), (2, 0), (0, -2), (0, 2)):
        yy, xx = ys + dy, xs + dx
        ok = (yy >= 0) & (yy < h) & (xx >= 0) & (xx < w)
        ok[ok] &= ~hot[yy[ok], xx[ok]]
        acc[ok] += mosaic[yy[ok], xx[ok]]
        n[ok] += 1
    good = n > 0
    out[ys[good], xs[good]] = (acc[good] / n[good]).astype(out.dtype)
    return out
