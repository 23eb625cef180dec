"""VABIQM: agreement with the full VDP on the selected pixels, cost, statistics."""

import numpy as np
import pytest

from btfrig.iqm import saliency, vabiqm, vdp
from btfrig.iqm.display import ViewingConditions
from btfrig.iqm.vabiqm import region_boxes
from btfrig.iqm.stimuli import bright_spot, smooth_texture

SIZE = (384, 512)


@pytest.fixture(scope="module")
def pair():
    reference = (smooth_texture(SIZE + (3,), sigma=2.0) * 255).astype(np.uint8)
    rng = np.random.default_rng(7)
    test = np.clip(reference.astype(np.int16) + rng.integers(-4, 5, reference.shape), 0, 255).astype(np.uint8)
    return reference, test


@pytest.fixture(scope="module")
def full(pair):
    return vdp(*pair)


def quarter_mask():
    mask = np.zeros(SIZE, bool)
    mask[96:288, 128:384] = True
    return mask


def test_matches_the_full_vdp_on_the_selected_pixels(pair, full):
    mask = quarter_mask()
    result = vabiqm(*pair, location_map=mask)
    # the per-pixel visibility (before the detection task's spatial pooling) is the full
    # image's: the boxes' margins cover the bands' filters
    ours, theirs = result.visibility_map[mask], full.visibility_map[mask]
    relative = np.abs(ours - theirs) / theirs.max()
    assert relative.mean() < 0.005 and np.percentile(relative, 99) < 0.05
    # P is pooled over the selected pixels only: the probability of seeing a difference
    # inside the attended region
    pooled = 1 - 0.5 ** (ours * ours.sum() / ours.max())
    np.testing.assert_allclose(result.probability_map[mask], pooled, atol=0.02)
    assert np.count_nonzero(result.probability_map[~mask]) == 0


def test_daly_model_matches_the_full_vdp_on_the_selected_pixels(pair):
    mask = quarter_mask()
    full = vdp(*pair, model="daly")
    result = vabiqm(*pair, location_map=mask, model="daly")
    assert result.visibility_map is None
    difference = np.abs(result.probability_map[mask] - full.probability_map[mask])
    # steep part of the psychometric curve: small filter-periodisation differences at
    # the box edges show most here
    assert difference.mean() < 0.005 and np.percentile(difference, 99) < 0.05
    assert result.p75_share == pytest.approx(np.mean(full.probability_map[mask] > 0.75), abs=0.01)


def test_whole_image_selection_is_the_vdp(pair, full):
    result = vabiqm(*pair, location_map=np.ones(SIZE, bool))
    np.testing.assert_allclose(result.probability_map, full.probability_map, atol=1e-5)
    assert result.processed_share == 1.0 and result.selected_share == 1.0


def test_cost_falls_with_the_selected_area(pair):
    # Boxes are at least 8 samples of the coarsest band: 8 * 16 = 128 px at 22 px/degree
    shares = []
    for half_side in (200, 120, 64):
        mask = np.zeros(SIZE, bool)
        mask[192 - half_side // 2:192 + half_side // 2, 256 - half_side:256 + half_side] = True
        result = vabiqm(*pair, location_map=mask, margin=32, viewing=ViewingConditions(ppd=22.0))
        shares.append(result.processed_share)
    assert all(a > b for a, b in zip(shares, shares[1:])), shares
    assert shares[-1] < 0.2


def test_statistics_are_over_the_selected_pixels_only(pair):
    mask = quarter_mask()
    result = vabiqm(*pair, location_map=mask)
    assert np.count_nonzero(result.probability_map[~mask]) == 0
    assert result.selected_share == pytest.approx(mask.mean())
    assert result.p75_share == pytest.approx(np.count_nonzero(result.probability_map[mask] > 0.75) / mask.sum())
    empty = vabiqm(*pair, location_map=np.zeros(SIZE, bool))
    assert empty.p75_share == 0.0 and empty.processed_share == 0.0


def test_location_map_comes_from_the_reference_saliency():
    reference, centre = bright_spot(shape=(256, 320))
    test = reference.copy()
    defect = np.s_[centre[0] - 4:centre[0] + 4, centre[1] - 4:centre[1] + 4]
    test[defect] -= 60  # a defect on the salient spot
    test[200:210, 20:30] += 40  # and one in a dull corner
    result = vabiqm(reference, test, saliency_range=(0.5, 1.0))
    expected = saliency(reference)
    np.testing.assert_array_equal(result.location_map, (expected >= 0.5) & (expected <= 1.0))
    assert result.location_map[centre] and not result.location_map[205, 25]
    # the defect is seen within the selected region (HDR-VDP's map of a uniform step peaks
    # at its edges, not at its centre); nothing is computed outside it
    assert result.probability_map[defect].max() > 0.5 and result.probability_map[205, 25] == 0.0
    assert 0 < result.selected_share < 0.2


def test_region_boxes_merge_only_when_it_saves_pixels():
    mask = np.zeros((200, 300), bool)
    mask[10:20, 10:20] = mask[30:40, 30:40] = mask[150:160, 250:260] = True
    boxes = region_boxes(mask, margin=16, min_side=32, align=8)
    assert len(boxes) == 2  # the two near regions share one box, the far one has its own
    covered = np.zeros_like(mask)
    for (top, left, bottom, right), own in boxes:
        assert 0 <= top < bottom <= 200 and 0 <= left < right <= 300
        assert top % 8 == 0 and left % 8 == 0 and bottom - top >= 32 and right - left >= 32
        assert own.shape == (bottom - top, right - left)
        assert not np.any(covered[top:bottom, left:right] & own)  # no pixel answered twice
        covered[top:bottom, left:right] |= own
    np.testing.assert_array_equal(covered, mask)
    # a diagonal pair far apart: one common box would waste the empty corners
    mask = np.zeros((400, 400), bool)
    mask[20:60, 20:60] = mask[340:380, 340:380] = True
    assert len(region_boxes(mask, margin=8, min_side=16)) == 2


@pytest.mark.parametrize("kwargs, message", [
    ({"location_map": np.ones((10, 10), bool)}, "location_map has shape"),
    ({"location_map": np.ones(SIZE, np.uint8)}, "boolean"),
    ({"saliency_range": (0.8, 0.2)}, "saliency_range"),
    ({"saliency_range": "high"}, "saliency_range"),
    ({"margin": -1}, "margin"),
])
def test_bad_options(pair, kwargs, message):
    with pytest.raises(ValueError, match=message):
        vabiqm(*pair, **kwargs)


def test_too_small_for_the_saliency_pyramid():
    small = np.zeros((128, 400), np.uint8)
    with pytest.raises(ValueError, match="at least 256"):
        vabiqm(small, small)
    with pytest.raises(ValueError, match="shape"):
        vabiqm(np.zeros((300, 300), np.uint8), np.zeros((300, 301), np.uint8))
