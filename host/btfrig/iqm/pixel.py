"""Pixel-wise error measures: mean squared error and peak signal-to-noise ratio."""

from __future__ import annotations

import numpy as np

from btfrig.iqm._validate import as_pair, data_range_for


def mse(reference, test) -> float:
    """Mean squared error between two images.

    Parameters
    ----------
    reference, test : array_like
        Images of the same shape, 2-D (H, W) or 3-D (H, W, C), any numeric dtype.

    Returns
    -------
    float
        ``mean((reference - test) ** 2)``, computed in float64.

    Raises
    ------
    ValueError
        If the shapes differ, a dtype is not numeric, or an image holds NaN or inf.

    Notes
    -----
    The classic fidelity measure; see Wang and Bovik, "Mean squared error: love it or
    leave it?", IEEE Signal Processing Magazine 26(1), 2009, for why it is a poor
    predictor of perceived quality (and hence the other metrics in this package).

    Examples
    --------
    >>> import numpy as np
    >>> mse(np.zeros((4, 4)), np.full((4, 4), 2.0))
    4.0
    """
    a, b = as_pair(reference, test)
    diff = a.astype(np.float64) - b.astype(np.float64)
    return float(np.mean(diff * diff))


def psnr(reference, test, *, data_range: float | None = None) -> float:
    """Peak signal-to-noise ratio in decibels.

    Parameters
    ----------
    reference, test : array_like
        Images of the same shape, 2-D (H, W) or 3-D (H, W, C).
    data_range : float, optional
        The span of possible pixel values (the "peak"). Default: implied by an integer
        dtype (255 for uint8, 65535 for uint16); required for floating-point images.

    Returns
    -------
    float
        ``10 log10(data_range**2 / mse)``; ``inf`` for identical images.

    Raises
    ------
    ValueError
        As `mse`, and when `data_range` is missing for float images or not positive.

    Notes
    -----
    Same definition as ``skimage.metrics.peak_signal_noise_ratio``; see e.g. Huynh-Thu
    and Ghanbari, "Scope of validity of PSNR in image/video quality assessment",
    Electronics Letters 44(13), 2008.

    Examples
    --------
    >>> import numpy as np
    >>> reference = np.full((8, 8), 100, np.uint8)
    >>> round(psnr(reference, reference + 5), 2)  # 10 log10(255**2 / 25)
    34.15
    """
    a, b = as_pair(reference, test)
    peak = data_range_for(a, data_range)
    error = mse(a, b)
    if error == 0.0:
        return float("inf")
    return float(10.0 * np.log10(peak * peak / error))
