"""One rendering against the reference rendering, with every metric of the study.

The renders are shown as a display would show them: linear radiance times one exposure
for the whole study (set by the reference render, so that its brightest surface
pixels reach white, as a photographer exposes a print), sRGB-encoded to 8 bits. The
metrics then see the displayed images under the thesis's viewing conditions (24-inch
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
from btfrig.iqm.display import linear_to_srgb
from btfrig.iqm.vdp import share_above

# The share of the brightest surface pixels allowed to clip at the study's exposure.
CLIP_SHARE = 0.005
# The probability above which a pixel's difference counts as seen (thesis §6.2.1).
SEEN_PROBABILITY = 0.75


def exposure_for(radiance: np.ndarray, mask: np.ndarray) -> float:
    """The factor that brings the reference's surface to the display's range: its
    brightest `CLIP_SHARE` of surface pixels (largest channel) at white."""
    values = radiance[mask].max(axis=-1) if mask.any() else radiance.max(axis=-1).ravel()
    white = float(np.quantile(values, 1.0 - CLIP_SHARE)) if values.size else 0.0
    return 1.0 / white if white > 0 and np.isfinite(white) else 1.0


def displayed(radiance: np.ndarray, exposure: float) -> np.ndarray:
    """uint8 (H, W, 3) sRGB: what the screen shows of `radiance` at `exposure`."""
    linear = np.clip(np.asarray(radiance, np.float32) * np.float32(exposure), 0.0, 1.0)
    return np.round(linear_to_srgb(linear) * 255.0).astype(np.uint8)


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
        Displayed images (`displayed`), same shape.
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
