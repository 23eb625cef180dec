"""Viewing-conditions model: geometry, sRGB decoding, luminance range, bad values."""

import math

import numpy as np
import pytest

from btfrig.iqm.display import Display, linear_to_srgb, srgb_to_linear


def test_default_is_the_thesis_monitor_at_70_cm():
    display = Display()
    # 24-inch 16:9 panel: 0.5313 m wide for 1920 px; one degree at 0.7 m is 12.22 mm.
    width_m = 24 * 0.0254 * 16 / math.hypot(16, 9)
    expected = 1920 / width_m * 2 * 0.7 * math.tan(math.radians(0.5))
    assert display.pixels_per_degree() == pytest.approx(expected, rel=1e-9)
    assert 44.0 < display.pixels_per_degree() < 44.5


def test_ppd_grows_with_distance_and_shrinks_with_screen_size():
    near, far = Display(distance_m=0.5), Display(distance_m=1.4)
    assert far.pixels_per_degree() == pytest.approx(2.8 * near.pixels_per_degree(), rel=1e-3)
    assert Display(diagonal_inches=48).pixels_per_degree() == pytest.approx(Display().pixels_per_degree() / 2, rel=1e-9)


def test_luminance_spans_black_level_to_peak():
    display = Display(peak_luminance=200.0, black_level=1.0)
    lum = display.luminance(np.array([[0, 255]], np.uint8))
    assert lum.dtype == np.float32
    np.testing.assert_allclose(lum, [[1.0, 200.0]], rtol=1e-6)
    # sRGB mid-grey 0.5 is 21.4 % of linear light (IEC 61966-2-1)
    mid = display.luminance(np.array([[0.5]]), data_range=1.0)
    assert mid[0, 0] == pytest.approx(1.0 + 199.0 * 0.21404, rel=1e-4)


def test_rgb_uses_rec709_weights_and_integer_paths_agree_with_float():
    display = Display()
    rgb = np.zeros((1, 3, 3), np.uint8)
    rgb[0, 0, 0] = rgb[0, 1, 1] = rgb[0, 2, 2] = 255
    lum = display.luminance(rgb)
    np.testing.assert_allclose((lum - 0.5) / 99.5, [[0.2126, 0.7152, 0.0722]], rtol=1e-5)
    rng = np.random.default_rng(3)
    for dtype, top in ((np.uint8, 255), (np.uint16, 65535)):
        image = rng.integers(0, top + 1, (20, 30, 3)).astype(dtype)
        np.testing.assert_allclose(display.luminance(image), display.luminance(image.astype(np.float64), data_range=top),
                                   rtol=1e-5)


def test_linear_flag_skips_srgb_and_inverse_round_trips():
    display = Display()
    assert display.luminance(np.array([[0.5]]), data_range=1.0, linear=True)[0, 0] == pytest.approx(0.5 + 99.5 * 0.5)
    values = np.linspace(0, 1, 11)
    np.testing.assert_allclose(linear_to_srgb(srgb_to_linear(values)), values, atol=1e-6)
    lum = np.array([[0.5, 10.0, 50.0, 100.0]])
    np.testing.assert_allclose(display.luminance(display.values_for_luminance(lum), data_range=1.0), lum, rtol=1e-5)


@pytest.mark.parametrize("kwargs, field", [
    ({"distance_m": 0.0}, "distance_m"),
    ({"diagonal_inches": -3}, "diagonal_inches"),
    ({"peak_luminance": float("nan")}, "peak_luminance"),
    ({"black_level": 150.0}, "black_level"),
    ({"resolution": (0, 1080)}, "resolution"),
])
def test_bad_display_values_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Display(**kwargs)


def test_bad_images_are_refused():
    display = Display()
    with pytest.raises(ValueError, match="data_range is required"):
        display.luminance(np.zeros((4, 4), np.float32))
    with pytest.raises(ValueError, match="channels"):
        display.luminance(np.zeros((4, 4, 2), np.uint8))
    with pytest.raises(ValueError, match="NaN"):
        display.luminance(np.full((4, 4), np.nan), data_range=1.0)
    with pytest.raises(ValueError, match="outside the display's range"):
        display.values_for_luminance(np.array([500.0]))


def test_viewing_conditions_bundle_display_ppd_range_and_coding():
    from btfrig.iqm.display import ViewingConditions

    viewing = ViewingConditions(display=Display(black_level=1.0), data_range=1.0)
    assert viewing.pixels_per_degree == pytest.approx(Display().pixels_per_degree())
    assert ViewingConditions(ppd=30.0).pixels_per_degree == 30.0
    np.testing.assert_allclose(viewing.luminance(np.array([[0.0, 1.0]])), [[1.0, 100.0]], rtol=1e-6)
    linear = ViewingConditions(data_range=1.0, linear=True)
    assert float(linear.luminance(np.array([[0.5]]))[0, 0]) == pytest.approx(0.5 + 0.5 * 99.5)
    for kwargs, message in (({"ppd": -1.0}, "ppd"), ({"data_range": 0}, "data_range"),
                            ({"display": "sRGB"}, "Display"), ({"linear": "yes"}, "linear")):
        with pytest.raises(ValueError, match=message):
            ViewingConditions(**kwargs)
