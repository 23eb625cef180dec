"""VDP: both models' behaviour, the Daly model's calibration at its own CSF threshold, bad input.

Agreement of the default (HDR-VDP) model with HDR-VDP-3.0.7: tests/test_iqm_agreement.py.
"""

import numpy as np
import pytest

from btfrig.iqm import vdp
from btfrig.iqm.csf import threshold_contrast
from btfrig.iqm.display import Display, ViewingConditions
from btfrig.iqm.stimuli import BACKGROUND_CD_M2, gabor_pair, smooth_texture

# P at the peak of a Gabor patch whose Michelson contrast is the model's own CSF threshold
# 1 / S(f, La) (btfrig.iqm.csf.threshold_contrast, Barten 1999) on a uniform 50 cd/m^2 field.
CALIBRATION_TOLERANCE = 0.05


UNIT = ViewingConditions(data_range=1.0)  # float images with 1.0 as full white


def peak_probability(frequency, contrast, model="daly", **kwargs):
    """The Daly model's P at the peak of a Gabor patch of this Michelson contrast."""
    reference, test = gabor_pair(frequency, contrast, **kwargs.pop("stimulus", {}))
    return float(vdp(reference, test, viewing=UNIT, model=model, **kwargs).probability_map.max())


@pytest.mark.parametrize("frequency", [2.0, 4.0, 8.0, 16.0])
def test_gabor_at_the_csf_threshold_is_seen_half_the_time(frequency):
    threshold = float(threshold_contrast(frequency, BACKGROUND_CD_M2))
    assert peak_probability(frequency, threshold) == pytest.approx(0.5, abs=CALIBRATION_TOLERANCE)


def test_calibration_holds_off_the_band_centres_and_orientations():
    # 45 degrees and 5.6 cycles/degree: between two bands and between two orientations
    threshold = float(threshold_contrast(5.6, BACKGROUND_CD_M2))
    value = peak_probability(5.6, threshold, stimulus={"angle_rad": np.pi / 8})
    assert value == pytest.approx(0.5, abs=CALIBRATION_TOLERANCE)


def test_probability_rises_with_contrast():
    threshold = float(threshold_contrast(4.0, BACKGROUND_CD_M2))
    values = [peak_probability(4.0, k * threshold, stimulus={"size": 256}) for k in (0.5, 1.0, 1.5, 3.0)]
    assert all(a < b for a, b in zip(values, values[1:])), values
    assert values[0] < 0.15 and values[-1] > 0.95


# Multiples of Barten's threshold contrast that each model sees about half the time at
# 4 cycles/degree: the HDR-VDP model (like HDR-VDP-3's detection task) is many times less
# sensitive than Barten's CSF to a lone Gabor patch.
NEAR_THRESHOLD = {"daly": 1.2, "hdrvdp": 14.0}


@pytest.mark.parametrize("model", ["hdrvdp", "daly"])
def test_probability_falls_with_viewing_distance(model):
    # the same pixels: a Gabor of 8 cycles/degree at 0.7 m, near the model's threshold there
    contrast = NEAR_THRESHOLD[model] * float(threshold_contrast(8.0, BACKGROUND_CD_M2))
    reference, test = gabor_pair(8.0, contrast, size=384)
    values = [float(vdp(reference, test, viewing=ViewingConditions(display=Display(distance_m=d), data_range=1.0),
                             model=model).probability_map.max())
              for d in (0.5, 0.7, 1.0, 1.5, 2.5)]
    assert all(a > b for a, b in zip(values, values[1:])), values
    texture = smooth_texture((256, 256, 3), sigma=1.0)
    noise = {"daly": 0.01, "hdrvdp": 0.05}[model]
    noisy = np.clip(texture + np.random.default_rng(1).normal(0, noise, texture.shape), 0, 1)
    shares = [vdp(texture, noisy, viewing=ViewingConditions(display=Display(distance_m=d), data_range=1.0),
                  model=model).p75_share for d in (0.5, 1.0, 2.0)]
    assert shares[0] > shares[1] > shares[2]


@pytest.mark.parametrize("model", ["hdrvdp", "daly"])
def test_identical_images_give_zero_everywhere(model):
    rng = np.random.default_rng(0)
    for image in (rng.integers(0, 256, (200, 300, 3), dtype=np.uint8), smooth_texture((128, 96)).astype(np.float64)):
        result = vdp(image, image.copy(), viewing=None if image.dtype == np.uint8 else UNIT, model=model)
        assert result.probability_map.shape == image.shape[:2]
        assert result.probability_map.dtype == np.float32
        assert np.count_nonzero(result.probability_map) == 0
        assert result.p75_share == 0.0 and result.p95_share == 0.0


@pytest.mark.parametrize("model", ["hdrvdp", "daly"])
def test_masking_hides_a_signal_on_a_busy_background(model):
    display = Display()
    threshold = float(threshold_contrast(4.0, BACKGROUND_CD_M2))
    ref_flat, test_flat = gabor_pair(4.0, 1.6 * NEAR_THRESHOLD[model] * threshold, size=256)
    on_flat = vdp(ref_flat, test_flat, viewing=UNIT, model=model).probability_map.max()
    # the same luminance increment added to a high-contrast grating of the same frequency
    _, masker = gabor_pair(4.0, max(40.0, 5 * NEAR_THRESHOLD[model]) * threshold, size=256)
    masker_lum = display.luminance(masker, data_range=1.0).astype(np.float64)
    signal = display.luminance(test_flat, data_range=1.0) - BACKGROUND_CD_M2
    masked_test = display.values_for_luminance(masker_lum + signal)
    on_masker = vdp(masker, masked_test, viewing=UNIT, model=model).probability_map.max()
    assert on_flat > 0.9 and on_masker < 0.5 * on_flat


@pytest.mark.parametrize("model", ["hdrvdp", "daly"])
def test_shares_and_range(model):
    texture = smooth_texture((160, 200, 3), sigma=1.5)
    noisy = np.clip(texture + np.random.default_rng(2).normal(0, 0.02, texture.shape), 0, 1)
    result = vdp(texture, noisy, viewing=UNIT, model=model)
    p = result.probability_map
    assert 0.0 <= p.min() and p.max() <= 1.0
    assert result.p75_share == pytest.approx(np.mean(p > 0.75))
    assert result.p95_share == pytest.approx(np.mean(p > 0.95))
    assert 0 < result.p95_share <= result.p75_share < 1


def test_explicit_ppd_overrides_the_display_geometry():
    texture = smooth_texture((128, 128))
    noisy = np.clip(texture + 0.01 * np.random.default_rng(3).standard_normal(texture.shape), 0, 1)
    far = Display(distance_m=1.4)
    a = vdp(texture, noisy, viewing=ViewingConditions(ppd=far.pixels_per_degree(), data_range=1.0))
    b = vdp(texture, noisy, viewing=ViewingConditions(display=far, data_range=1.0))
    np.testing.assert_array_equal(a.probability_map, b.probability_map)


@pytest.mark.parametrize("reference, test, kwargs, message", [
    (np.zeros((64, 64)), np.zeros((64, 65)), {"viewing": UNIT}, "shape"),
    (np.full((64, 64), np.nan), np.zeros((64, 64)), {"viewing": UNIT}, "NaN"),
    (np.zeros((64, 64), dtype="U1"), np.zeros((64, 64), dtype="U1"), {}, "dtype"),
    (np.zeros((64, 64), np.complex64), np.zeros((64, 64), np.complex64), {"viewing": UNIT}, "complex"),
    (np.zeros((16, 64), np.uint8), np.zeros((16, 64), np.uint8), {}, "at least 32"),
    (np.zeros((64, 64), np.float32), np.zeros((64, 64), np.float32), {}, "data_range is required"),
    (np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8), {"levels": 6}, "levels need at least"),
    (np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8), {"model": "hdr-vdp-3"}, "model"),
    (np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8), {"orientations": 6}, "has 4 orientations"),
    (np.zeros((64, 64), np.uint8), np.zeros((64, 64), np.uint8), {"beta": 0}, "beta"),
    (np.zeros((64, 64, 2), np.uint8), np.zeros((64, 64, 2), np.uint8), {}, "channels"),
])
def test_bad_input_raises_value_error_saying_what(reference, test, kwargs, message):
    with pytest.raises(ValueError, match=message):
        vdp(reference, test, **kwargs)


@pytest.mark.parametrize("background", [2.0, 20.0])
def test_calibration_follows_the_adapting_luminance(background):
    threshold = float(threshold_contrast(4.0, background))
    value = peak_probability(4.0, threshold, stimulus={"size": 384, "background": background})
    assert value == pytest.approx(0.5, abs=CALIBRATION_TOLERANCE)


def test_the_same_contrast_is_harder_to_see_in_the_dark():
    contrast = 1.5 * float(threshold_contrast(4.0, 50.0))
    bright = peak_probability(4.0, contrast, stimulus={"size": 256, "background": 50.0})
    dim = peak_probability(4.0, contrast, stimulus={"size": 256, "background": 2.0})
    assert bright > 0.8 and dim < 0.3
