"""One rendering against the reference rendering, with every metric of the study.

The renders are compared as a display shows them: the renderer's 8-bit sRGB
(`Rendering.srgb`, radiance 1 — a white Lambertian surface facing the lamp — at
white), the same exposure for every render, so no database is brightened to look like
another. The metrics see them under the thesis's viewing conditions (24-inch
1920 × 1080 screen at 0.7 m, `btfrig.iqm.display`):

- VDP (HDR-VDP by default, `btfrig.iqm.vdp`): the share of the **surface's** pixels with
  a detection probability above 0.75, the thesis's statistic (§6.2.1, after Myszkowski
  1998) for figure 5.9; the share above 0.95 beside it. The background is the same in
  both renders, so counting it would only dilute the share by how much of the frame the
  sample fills.
- VABIQM (`btfrig.iqm.vabiqm`, thesis chapter 7): the same share over the salient pixels.
- SSIM (`btfrig.iqm.ssim`, Wang et al. 2004) of the displayed colour images.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from btfrig.iqm import ssim, vabiqm, vdp
from btfrig.iqm.vdp import share_above

# The probability above which a pixel's difference counts as seen (thesis §6.2.1).
SEEN_PROBABILITY = 0.75


@dataclass(frozen=True)
class Comparison:
    """The study's figures for one test rendering against the reference.

    `probability_map` is the VDP's float32 (H, W) map, kept for the report.
    """

    vdp_p75_share: float
    vdp_p95_share: float
    vabiqm_p75_share: float
    ssim: float
    probability_map: np.ndarray

    def figures(self) -> dict:
        return {"vdp_p75_share": self.vdp_p75_share, "vdp_p95_share": self.vdp_p95_share,
                "vabiqm_p75_share": self.vabiqm_p75_share, "ssim": self.ssim}


def compare(reference: np.ndarray, test: np.ndarray, mask: np.ndarray, *, metrics: tuple[str, ...] = ("vdp", "vabiqm", "ssim")
            ) -> Comparison:
    """Compare two displayed renders (uint8 (H, W, 3)) over the surface `mask` (bool (H, W)).

    Parameters
    ----------
    reference, test : uint8 array (H, W, 3)
        Displayed images (`Rendering.srgb`), same shape.
    mask : bool array (H, W)
        The pixels on the sample's surface: the VDP share counts only these.
    metrics : tuple of str, keyword-only
        Which metrics to run; a metric left out reports NaN (the search runs only the VDP).

    Returns
    -------
    Comparison

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(1)
    >>> image = rng.integers(40, 200, (256, 256, 3)).astype(np.uint8)
    >>> same = compare(image, image, np.ones((256, 256), bool))
    >>> same.vdp_p75_share, same.vabiqm_p75_share, round(same.ssim, 6)
    (0.0, 0.0, 1.0)
    """
    if reference.shape != test.shape or reference.shape[:2] != mask.shape:
        raise ValueError(f"renders of shape {reference.shape} and {test.shape} with a mask of {mask.shape}: "
                         "the study compares renders of one scene")
    nan = float("nan")
    p75 = p95 = va = structural = nan
    probability = np.zeros(mask.shape, np.float32)
    if "vdp" in metrics:
        result = vdp(reference, test)
        probability = result.probability_map
        p75 = share_above(probability, SEEN_PROBABILITY, mask)
        p95 = share_above(probability, 0.95, mask)
    if "vabiqm" in metrics:
        va = float(vabiqm(reference, test).p75_share)
    if "ssim" in metrics:
        structural = float(ssim(reference, test, channel_axis=2))
    return Comparison(p75, p95, va, structural, probability)
