"""Itti-Koch saliency (SaliencyToolbox stages): pop-out targets win, fixations, the map's form, bad input.

Agreement with the toolbox itself is checked in tests/test_iqm_agreement.py.
"""

import numpy as np
import pytest

from btfrig.iqm import saliency
from btfrig.iqm.saliency import fixations, saliency_maps
from btfrig.iqm.stimuli import bright_spot, red_among_green, tilted_among_vertical

# Maps live at pyramid level 5 (16 px per cell); the maximum lands within about one cell
# (plus the pyramid's half-sample offsets) of the target's centre.
HIT_RADIUS = 24


def argmax(image, cell=(1.0, 1.0)):
    """Image coordinates of the centre of the map's largest cell."""
    r, c = np.unravel_index(int(np.argmax(image)), image.shape)
    return ((r + 0.5) * cell[0], (c + 0.5) * cell[1])


def distance(a, b):
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


@pytest.mark.parametrize("target", [(5, 8), (1, 2), (9, 13)])
def test_red_disc_among_green_ones_pops_out(target):
    image, centre = red_among_green(target=target)
    maps = saliency_maps(image)
    assert distance(argmax(maps.saliency, maps.cell), centre) < HIT_RADIUS
    assert distance(argmax(maps.colour, maps.cell), centre) < HIT_RADIUS
    assert distance(fixations(image, 1)[0], centre) < HIT_RADIUS


@pytest.mark.parametrize("target", [(3, 4), (5, 8)])
def test_tilted_bar_among_vertical_ones_pops_out(target):
    image, centre = tilted_among_vertical(target=target)
    maps = saliency_maps(image)
    assert distance(argmax(maps.saliency, maps.cell), centre) < HIT_RADIUS
    assert distance(argmax(maps.orientation, maps.cell), centre) < HIT_RADIUS
    assert not maps.colour.any()  # a grey image has no colour feature


def test_fixations_visit_the_targets_in_order_of_salience_and_do_not_repeat():
    image = np.full((512, 512), 40, np.uint8)
    image[80:112, 80:112] = 250
    image[380:412, 300:332] = 170
    image[300:332, 60:92] = 110
    first, second, third = fixations(image, 3)
    assert distance(first, (96, 96)) < HIT_RADIUS
    assert distance(second, (396, 316)) < HIT_RADIUS
    assert distance(third, (316, 76)) < HIT_RADIUS
    with pytest.raises(ValueError, match="count"):
        fixations(image, 0)


@pytest.mark.parametrize("normalization", ["maxima", "iterative"])
def test_bright_spot_pops_out(normalization):
    image, centre = bright_spot()
    assert distance(argmax(saliency(image, normalization=normalization)), centre) < HIT_RADIUS


def test_map_form_and_uniform_image():
    image, _ = red_among_green()
    result = saliency(image)
    assert result.shape == image.shape[:2] and result.dtype == np.float32
    assert result.min() >= 0.0 and result.max() == pytest.approx(1.0)
    flat = saliency(np.full((256, 256, 3), 128, np.uint8))
    assert np.count_nonzero(flat) == 0


def test_grey_and_rgb_grey_agree_and_colour_weight_matters():
    image, centre = tilted_among_vertical()
    np.testing.assert_allclose(saliency(image), saliency(np.dstack([image] * 3)), atol=1e-6)
    discs, centre = red_among_green()
    without_colour = saliency(discs, weights=(1.0, 0.0, 1.0))
    assert distance(argmax(without_colour), centre) > HIT_RADIUS  # colour was what singled it out


@pytest.mark.parametrize("image, kwargs, message", [
    (np.zeros((200, 300), np.uint8), {}, "at least 256"),
    (np.zeros((256, 256), dtype="U1"), {}, "dtype"),
    (np.zeros((256, 256, 3), np.complex64), {"data_range": 1.0}, "complex"),
    (np.full((256, 256), np.nan), {"data_range": 1.0}, "NaN"),
    (np.zeros((256, 256, 2), np.uint8), {}, "channels"),
    (np.zeros((256, 256), np.float32), {}, "data_range is required"),
    (np.zeros((256, 256), np.uint8), {"normalization": "softmax"}, "normalization"),
    (np.zeros((256, 256), np.uint8), {"weights": (1, -1, 1)}, "weights"),
])
def test_bad_input(image, kwargs, message):
    with pytest.raises(ValueError, match=message):
        saliency(image, **kwargs)
