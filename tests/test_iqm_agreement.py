"""Agreement with the published implementations our models follow (tests/data/iqm-peers/).

Saliency against SaliencyToolbox 2.3 (Walther and Koch 2006). The figures are tabulated
in docs/iqm.md (docs/figures/make_iqm_agreement.py).
"""

import numpy as np
import pytest

from tests.iqm_peers import saliency_agreement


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
