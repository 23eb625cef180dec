"""Visual Attention Based Image Quality Metric, VABIQM (Azari 2018, chapter 7, fig. 7.1).

The thesis combines two bottom-up models: Itti's saliency map selects where an observer
looks, and the VDP is computed only there. In its words (section 7.2), depending on how
finely the saliency map segments the image and on the minimal and maximal selected grey
levels (0 for minimum, 1 for maximum focus of attention), a *location map* is derived
from one of the two input images, and the VDP is applied to the areas it selects. So
the VDP's cost falls with the selected area (section 7.3.3: O(N + M log M) for M selected
of N pixels).

Here the location map is the reference's saliency map (scaled to [0, 1]) inside
`saliency_range`. Its connected regions are boxed, each box is grown by a margin that
covers the VDP's filters (and merged with another box when that costs no extra pixels),
and the VDP runs on each box alone. With the Daly model each box uses the global adaptation
luminance of the whole reference, so the result matches the full-image VDP on the
selected pixels. With the HDR-VDP model (default) the boxes give the per-pixel
visibility S, which matches the full image's on the selected pixels; its detection
task's spatial pooling then runs over the selected pixels only, i.e. P is the
probability of seeing a difference *within the attended regions*.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from btfrig.iqm import bands as bank
from btfrig.iqm.csf import DEFAULT_FIELD_DEG
from btfrig.iqm.display import ViewingConditions, viewing_or_default
from btfrig.iqm.hdrvdp import pooled_probability
from btfrig.iqm.saliency import MIN_SIDE as SALIENCY_MIN_SIDE
from btfrig.iqm.saliency import saliency as saliency_map_of
from btfrig.iqm.vdp import geometric_mean, prepare, probability_map, share_above, visibility_map

# In samples of the coarsest band (16 px for the HDR-VDP model at the thesis's
# 44 px/degree, 32 px for the Daly model): the margin around each selected region, and
# the smallest box side the VDP runs on. With 1 sample the HDR-VDP model's per-pixel
# visibility on the selected pixels differs from the full image's by 0.0001 of its
# maximum on average (bench pair, centre quarter; 2 samples: 0.00008; no margin: 0.0004),
# and the HDR-VDP model pads each box by at least one more mirrored sample of its own.
# tests/test_iqm_vabiqm.py checks < 0.005.
MARGIN_SAMPLES = 1
MIN_TILE_SAMPLES = 4


@dataclass(frozen=True)
class VabiqmResult:
    """Result of `vabiqm`.

    Attributes
    ----------
    probability_map : float32 array (H, W)
        VDP detection probability on the selected pixels, 0 elsewhere.
    visibility_map : float32 array (H, W) or None
        HDR-VDP model: the per-pixel visibility S on the selected pixels (0 elsewhere),
        before the spatial pooling over them; None for the Daly model.
    location_map : bool array (H, W)
        The selected pixels.
    saliency_map : float32 array (H, W) or None
        The reference's saliency in [0, 1] (None when a location map was given).
    p75_share, p95_share : float
        Share of the *selected* pixels with P > 0.75 and P > 0.95.
    selected_share : float
        Share of the image's pixels that are selected.
    processed_share : float
        Pixels the VDP ran on (selected boxes plus margins) over the image's pixels: its
        cost. Boxes may overlap, so this can exceed the share of distinct pixels covered.
    """

    probability_map: np.ndarray
    location_map: np.ndarray
    saliency_map: np.ndarray | None
    p75_share: float
    p95_share: float
    selected_share: float
    processed_share: float
    visibility_map: np.ndarray | None = None


def vabiqm(
    reference,
    test,
    *,
    viewing: ViewingConditions | None = None,
    model: str = "hdrvdp",
    saliency_range: tuple[float, float] = (0.5, 1.0),
    location_map=None,
    margin: int | None = None,
    normalization: str = "iterative",
    levels: int | None = None,
    orientations: int = 4,
    beta: float = 3.5,
    masking_slope: float = 0.7,
    sensitivity_scale: float = 1.0,
    field_deg: float = DEFAULT_FIELD_DEG,
) -> VabiqmResult:
    """VDP on the salient regions of the reference (Azari 2018, chapter 7).

    Parameters
    ----------
    reference, test : array (H, W) or (H, W, 3)
        Display values, same shape; at least 256 px on each side (the saliency pyramid).
    viewing : ViewingConditions, optional
        Display, pixels per degree, value range and coding, as for `vdp`.
    model : {"hdrvdp", "daly"}, default "hdrvdp"
        The VDP model, as for `vdp`.
    saliency_range : (float, float), default (0.5, 1.0)
        The minimal and maximal selected grey levels of the saliency map (scaled to
        [0, 1]): pixels whose saliency lies in this closed range are selected.
    location_map : bool array (H, W), optional
        A ready location map; skips the saliency step.
    margin : int, optional
        Pixels added around each selected region before the VDP runs on it; default
        the sampling step of the coarsest band (at the thesis's 44 px/deg: 16 px for
        the HDR-VDP model, 32 px for the Daly model).
    normalization : {"iterative", "maxima"}, default "iterative"
        Saliency map normalisation, see `saliency`.
    levels, orientations, beta, masking_slope, sensitivity_scale, field_deg
        VDP parameters, see `vdp`; `levels` defaults to what the whole image allows,
        so that every region is analysed with the same bands.

    Returns
    -------
    VabiqmResult

    References
    ----------
    Azari, B. (2018). PhD thesis, chapter 7 (VABIQM). Itti, Koch and Niebur (1998);
    Daly (1993); Mantiuk et al. (2011): see `saliency` and `vdp`.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> reference = rng.integers(60, 190, (256, 256)).astype(np.uint8)
    >>> test = np.clip(reference + rng.normal(0, 25, reference.shape), 0, 255).astype(np.uint8)
    >>> selected = np.zeros((256, 256), bool)
    >>> selected[64:192, 64:192] = True             # attend to the centre only
    >>> result = vabiqm(reference, test, location_map=selected)
    >>> result.selected_share, bool(result.probability_map[~selected].any())
    (0.25, False)
    >>> bool(result.p75_share > 0.5)
    True
    """
    # luminance per box only: the unselected pixels need none
    ref, tst, options = prepare(reference, test, viewing=viewing, levels=levels, orientations=orientations,
                                beta=beta, masking_slope=masking_slope, sensitivity_scale=sensitivity_scale,
                                field_deg=field_deg, model=model, luminance=False)
    viewing = viewing_or_default(viewing)
    data_range = viewing.data_range
    height, width = ref.shape[:2]
    saliency = None
    if location_map is None:
        low, high = _check_range(saliency_range)
        if min(height, width) < SALIENCY_MIN_SIDE:
            raise ValueError(f"image is {height}x{width} pixels; VABIQM's saliency map needs at least "
                             f"{SALIENCY_MIN_SIDE} on each side (or pass location_map)")
        saliency = saliency_map_of(np.asarray(reference), data_range=data_range, normalization=normalization)
        selected = (saliency >= low) & (saliency <= high)
    else:
        selected = np.asarray(location_map)
        if selected.shape != (height, width):
            raise ValueError(f"location_map has shape {selected.shape}; the images are {height}x{width}")
        if selected.dtype != bool:
            raise ValueError(f"location_map must be a boolean array, got dtype {selected.dtype}")

    step = bank.band_step(options.levels)
    if margin is None:
        margin = MARGIN_SAMPLES * step
    elif not isinstance(margin, (int, np.integer)) or margin < 0:
        raise ValueError(f"margin must be a non-negative integer number of pixels, got {margin!r}")

    adaptation = geometric_mean(viewing.luminance(ref)) if options.model == "daly" else None
    per_pixel = np.zeros((height, width), np.float32)  # S (HDR-VDP) or P (Daly)
    processed = 0
    for (top, left, bottom, right), own in region_boxes(selected, margin=int(margin), min_side=MIN_TILE_SAMPLES * step,
                                                          align=step):
        ref_tile = viewing.luminance(np.ascontiguousarray(ref[top:bottom, left:right]))
        test_tile = viewing.luminance(np.ascontiguousarray(tst[top:bottom, left:right]))
        if options.model == "hdrvdp":
            tile = visibility_map(ref_tile, test_tile, options)
        else:
            tile = probability_map(ref_tile, test_tile, options, adaptation)
        per_pixel[top:bottom, left:right][own] = tile[own]
        processed += (bottom - top) * (right - left)
    visibility = None
    if options.model == "hdrvdp":
        visibility = per_pixel
        probability = pooled_probability(visibility, selected) if selected.any() else per_pixel
    else:
        probability = per_pixel

    count = int(np.count_nonzero(selected))
    return VabiqmResult(
        probability_map=probability,
        location_map=selected,
        saliency_map=saliency,
        p75_share=share_above(probability, 0.75, selected) if count else 0.0,
        p95_share=share_above(probability, 0.95, selected) if count else 0.0,
        selected_share=count / (height * width),
        processed_share=processed / (height * width),
        visibility_map=visibility,
    )


def _check_range(saliency_range) -> tuple[float, float]:
    try:
        low, high = (float(v) for v in saliency_range)
    except (TypeError, ValueError):
        raise ValueError(f"saliency_range must be two numbers (low, high), got {saliency_range!r}") from None
    if not (0.0 <= low <= high <= 1.0):
        raise ValueError(f"saliency_range must satisfy 0 <= low <= high <= 1, got {saliency_range!r}")
    return low, high


def region_boxes(selected: np.ndarray, *, margin: int, min_side: int,
                 align: int = 1) -> list[tuple[tuple[int, int, int, int], np.ndarray]]:
    """Boxes covering the selected regions, each with the mask of the pixels it answers for.

    Each connected region gets its bounding box grown by `margin`, at least `min_side`
    on a side, with top and left on multiples of `align` (so the coarse bands of a box
    sample the same pixels as those of the whole image). Two boxes are merged when their
    common bounding box costs no more pixels than the two apart; otherwise they stay
    separate, may overlap, and each answers only for its own regions' pixels.

    Returns a list of ((top, left, bottom, right), mask of the box's own selected pixels).
    """
    height, width = selected.shape
    count, labels, stats, _ = cv2.connectedComponentsWithStats(selected.astype(np.uint8), connectivity=8)
    boxes: list[tuple[tuple[int, int, int, int], list[int]]] = []
    for label in range(1, count):
        x, y, w, h = (int(v) for v in stats[label, :4])
        top, left = (y - margin) // align * align, (x - margin) // align * align
        boxes.append((_grow((top, left, y + h + margin, x + w + margin), min_side, height, width, align), [label]))
    merged = True
    while merged and len(boxes) > 1:
        merged = False
        for i in range(len(boxes)):
            for j in range(i + 1, len(boxes)):
                (a, labels_a), (b, labels_b) = boxes[i], boxes[j]
                union = _grow((min(a[0], b[0]), min(a[1], b[1]), max(a[2], b[2]), max(a[3], b[3])),
                              min_side, height, width, align)
                if _area(union) <= _area(a) + _area(b):
                    boxes[i] = (union, labels_a + labels_b)
                    del boxes[j]
                    merged = True
                    break
            if merged:
                break
    out = []
    for (top, left, bottom, right), own in boxes:
        window = labels[top:bottom, left:right]
        out.append(((top, left, bottom, right), np.isin(window, own) if len(own) > 1 else window == own[0]))
    return out


def _area(box) -> int:
    return (box[2] - box[0]) * (box[3] - box[1])


def _grow(box, min_side: int, height: int, width: int, align: int) -> tuple[int, int, int, int]:
    """Clip `box` to the image, widen it to `min_side`, keep top and left aligned."""
    top, bottom = _span(box[0], box[2], min_side, height, align)
    left, right = _span(box[1], box[3], min_side, width, align)
    return top, left, bottom, right


def _span(low: int, high: int, min_side: int, limit: int, align: int) -> tuple[int, int]:
    """One side of a box: inside [0, limit], `low` on a multiple of `align`, >= min_side long."""
    low, high = max(low, 0), min(high, limit)
    low = min(low, max(high - min_side, 0)) // align * align
    high = max(high, min(low + min_side, limit))
    return low, high
