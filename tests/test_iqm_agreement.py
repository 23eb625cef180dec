"""Agreement with the published implementations our models follow (tests/data/iqm-peers/).

The VDP against HDR-VDP-3.0.7 (task 'detection') on 38 pairs, saliency against
SaliencyToolbox 2.3 (Walther and Koch 2006) on 10 images. The figures are tabulated in
docs/iqm.md (docs/figures/make_iqm_agreement.py). Each test asserts the issue's target
(all of them are reached).
"""

import numpy as np
import pytest

from tests.iqm_peers import saliency_agreement, vdp_agreement, vdp_summary


@pytest.fixture(scope="module")
def vdp_rows():
    return vdp_agreement()


def test_vdp_shares_rank_the_pairs_as_hdrvdp3_does(vdp_rows):
    summary = vdp_summary(vdp_rows)
    assert len(vdp_rows) == 38
    assert summary["spearman_p75"] >= 0.9, summary  # issue 13's target (0.74 before)
    assert summary["spearman_mean_p"] >= 0.9, summary


def test_vdp_shares_match_hdrvdp3(vdp_rows):
    summary = vdp_summary(vdp_rows)
    assert summary["mean_abs_p75"] <= 0.05, summary  # issue 13's target (0.32 before)
    identical = next(row for row in vdp_rows if row.distortion == "identical")
    assert identical.ours_p75 == 0.0 and identical.ours_mean == 0.0


def test_vdp_maps_correlate_with_hdrvdp3(vdp_rows):
    summary = vdp_summary(vdp_rows)
    assert summary["median_map_r"] >= 0.7, summary  # issue 13's target (0.26 before)
    local = [row for row in vdp_rows if row.mass_inside is not None]
    assert len(local) == 3
    # The three single-square distortions: the map's mass is in the square or within one
    # 8-px block of it (HDR-VDP-3's own maps keep 0.98-0.99 inside; our band filters
    # spill a few pixels further: 0.90 inside for the cell blur, which HDR-VDP-3 barely
    # sees, P <= 0.29, and where the two faint maps correlate least).
    for row in local:
        assert row.mass_near >= 0.95 and row.mass_inside >= 0.9 and row.map_r >= 0.4, row
    assert sum(row.map_r >= 0.9 for row in local) == 2, local


@pytest.fixture(scope="module")
def saliency_rows():
    return saliency_agreement()


def test_saliency_maps_agree_with_the_toolbox(saliency_rows):
    assert len(saliency_rows) == 10
    map_r = [row.map_r for row in saliency_rows]
    # issue 13 asks for a mean r >= 0.8; the toolbox's stages are reproduced, so the
    # maps agree almost exactly: every image >= 0.99.
    assert np.mean(map_r) >= 0.8
    assert min(map_r) >= 0.99, {row.id: round(row.map_r, 3) for row in saliency_rows}


def test_saliency_conspicuity_maps_agree_per_channel(saliency_rows):
    for name in ("Color", "Intensities", "Orientations"):
        values = [row.conspicuity_r[name] for row in saliency_rows if name in row.conspicuity_r]
        # colour and intensity agree exactly; orientation to within the toolbox's Gabor
        # border handling (0.84 at worst)
        assert min(values) >= (0.8 if name == "Orientations" else 0.99), (name, values)
    assert sum("Color" in row.conspicuity_r for row in saliency_rows) == 9  # the grey moon has none


def test_first_fixation_matches_the_toolbox(saliency_rows):
    hits = [row.id for row in saliency_rows if row.first_distance <= 1]
    # issue 13 asks for >= 8 of 10. The miss is the colour wheel: two mirror-image cells
    # differ by 0.15 % and the toolbox's time-stepped WTA network fires the other first.
    assert len(hits) >= 9, [(row.id, row.ours_first, row.theirs_first) for row in saliency_rows]
