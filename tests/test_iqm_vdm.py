"""Lubin's VDM: zero for identical images, growth with distortion, pooling, calibration."""

import numpy as np
import pytest

from btfrig.iqm import vdm
from btfrig.iqm.csf import threshold_contrast
from btfrig.iqm.display import Display, ViewingConditions
from btfrig.iqm.stimuli import BACKGROUND_CD_M2, gabor_pair, smooth_texture

UNIT = ViewingConditions(data_range=1.0)  # float images with 1.0 as full white


@pytest.fixture(scope="module")
def texture():
    return smooth_texture((256, 320, 3), sigma=1.5)


def noisy(image, amplitude, seed=5):
    noise = np.random.default_rng(seed).standard_normal(image.shape).astype(np.float32)
    return np.clip(image + amplitude * noise, 0, 1)


def test_identical_images_give_zero_jnd(texture):
    result = vdm(texture, texture.copy(), viewing=UNIT)
    assert result.jnd == 0.0 and np.count_nonzero(result.jnd_map) == 0
    assert result.jnd_map.shape == texture.shape[:2] and result.jnd_map.dtype == np.float32


def test_jnd_grows_with_distortion_amplitude(texture):
    values = [vdm(texture, noisy(texture, a), viewing=UNIT).jnd for a in (0.002, 0.005, 0.01, 0.02, 0.05)]
    assert all(a < b for a, b in zip(values, values[1:])), values


def test_spatial_pooling_exponent_moves_from_the_mean_to_the_maximum(texture):
    test = noisy(texture, 0.01)
    test[100:140, 100:140] = np.clip(test[100:140, 100:140] + 0.1, 0, 1)  # one strong local defect
    pooled = [vdm(texture, test, viewing=UNIT, spatial_exponent=q) for q in (1.0, 2.4, 4.0, 16.0, 64.0)]
    values = [r.jnd for r in pooled]
    assert all(a < b for a, b in zip(values, values[1:])), values
    jnd_map = pooled[0].jnd_map
    assert values[0] == pytest.approx(float(jnd_map.mean(dtype=np.float64)), rel=1e-5)
    assert values[-1] <= jnd_map.max() and values[-1] > 0.8 * jnd_map.max()


def test_channel_exponent_is_a_minkowski_norm(texture):
    test = noisy(texture, 0.01)
    low = vdm(texture, test, viewing=UNIT, channel_exponent=1.0).jnd_map
    high = vdm(texture, test, viewing=UNIT, channel_exponent=8.0).jnd_map
    assert np.all(low >= high - 1e-4)  # ||x||_1 >= ||x||_8, pixel by pixel


@pytest.mark.parametrize("frequency", [2.0, 4.0, 8.0])
def test_gabor_at_the_csf_threshold_is_about_one_jnd(frequency):
    threshold = float(threshold_contrast(frequency, BACKGROUND_CD_M2))
    reference, test = gabor_pair(frequency, threshold, size=384)
    at_threshold = vdm(reference, test, viewing=UNIT).jnd_map.max()
    assert 0.6 < at_threshold < 1.5
    reference, stronger = gabor_pair(frequency, 3 * threshold, size=384)
    assert vdm(reference, stronger, viewing=UNIT).jnd_map.max() > 2 * at_threshold


def test_jnd_falls_with_viewing_distance(texture):
    test = noisy(texture, 0.01)
    values = [vdm(texture, test, viewing=ViewingConditions(display=Display(distance_m=d), data_range=1.0)).jnd
              for d in (0.5, 1.0, 2.0)]
    assert values[0] > values[1] > values[2]


@pytest.mark.parametrize("reference, test, kwargs, message", [
    (np.zeros((256, 256)), np.zeros((256, 200)), {"viewing": UNIT}, "shape"),
    (np.full((256, 256), np.inf), np.zeros((256, 256)), {"viewing": UNIT}, "NaN or infinite"),
    (np.zeros((128, 256), np.uint8), np.zeros((128, 256), np.uint8), {}, "at least 256"),
    (np.zeros((256, 256), np.uint8), np.zeros((256, 256), np.uint8), {"transducer_exponents": (0.5, 2.0)}, "p > q"),
    (np.zeros((256, 256), np.uint8), np.zeros((256, 256), np.uint8), {"spatial_exponent": 0}, "spatial_exponent"),
    (np.array([[object()]] * 256 * 256).reshape(256, 256), np.zeros((256, 256)), {}, "dtype"),
])
def test_bad_input(reference, test, kwargs, message):
    with pytest.raises(ValueError, match=message):
        vdm(reference, test, **kwargs)
