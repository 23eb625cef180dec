"""The synthetic camera's sensor and files: noise as configured, dark current and hot
pixels that grow with exposure and temperature, DNGs that rawpy decodes bit-exactly,
metadata, determinism."""

from __future__ import annotations

import datetime as dt

import numpy as np
import pytest
import rawpy

from btfrig.atomic_file import write_atomic
from btfrig.rig import load_rig
from btfrig_sim.camera import SyntheticCamera, read_capture_info, warming_sensor
from btfrig_sim.camera.dng import SIM_EPOCH, encode_dng
from btfrig_sim.camera.colour import CameraColour
from btfrig_sim.camera.sensor import mosaic

ZERO = {"S1": 0.0, "S2": 0.0, "S3": 0.0, "S4": 30.0}


@pytest.fixture(scope="module")
def rig(rig_path):
    return load_rig(rig_path)


@pytest.fixture(scope="module")
def cam(rig, tmp_path_factory):
    return SyntheticCamera(rig, tmp_path_factory.mktemp("sensor"), seed=11, downscale=8)


def _raw(path) -> np.ndarray:
    with rawpy.imread(str(path)) as r:
        return r.raw_image_visible.astype(np.float64)


def test_dng_round_trips_bit_exactly_through_rawpy(tmp_path):
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 15521, size=(64, 96), dtype=np.uint16)
    data = encode_dng(
        frame, black_level=600, white_level=15520, exposure_s=0.5, sim_time_s=1.0,
        model="synthetic Nikon D750", colour=CameraColour(), focal_length_mm=105, description={"k": 1},
    )
    path = tmp_path / "x.dng"
    write_atomic(path, data)
    with rawpy.imread(str(path)) as r:
        assert np.array_equal(r.raw_image_visible, frame)
        assert r.raw_pattern.tolist() == [[0, 1], [3, 2]] and r.color_desc == b"RGBG"
        assert list(r.black_level_per_channel) == [600] * 4
        assert r.white_level == 15520
    assert not list(tmp_path.glob(".*"))  # no temporary file left behind


def test_capture_writes_the_sensor_output_and_its_metadata(cam):
    path = cam.capture(ZERO, light_on=True, sim_time_s=3725.25, exposure_s=0.25)
    assert path.name == f"DSC_{cam.next_frame - 1:04d}.dng" and path.parent == cam.out_dir
    info = read_capture_info(path)
    sim = info["simulation"]
    # Re-running the sensor for the same frame gives what rawpy decodes, bit for bit.
    again = cam.sensor.expose(mosaic(cam.render_rates(cam._sample_scene(ZERO, True))), 0.25, cam.temperature_c, sim["frame"])
    with rawpy.imread(str(path)) as r:
        assert np.array_equal(r.raw_image_visible, again)
        rgb = r.postprocess(use_camera_wb=True, output_bps=16, user_flip=0)
        assert rgb.shape == (cam.intrinsics.height, cam.intrinsics.width, 3)
    assert info["exposure_s"] == 0.25
    stamp = SIM_EPOCH + dt.timedelta(seconds=3725.25)
    assert info["datetime_original"] == stamp.strftime("%Y:%m:%d %H:%M:%S") == "2026:01:01 01:02:05"
    assert info["subsec_time_original"] == "250"
    assert info["model"] == "synthetic Nikon D750" and info["make"] == "btfrig"
    assert (info["black_level"], info["white_level"]) == (600, 15520)
    assert sim["joint_deg"] == ZERO and sim["light_on"] is True and sim["sim_time_s"] == 3725.25
    wi, wo = cam.sample_directions(ZERO)
    np.testing.assert_allclose(sim["wi_sample"], wi, atol=1e-8)
    np.testing.assert_allclose(sim["wo_sample"], wo, atol=1e-8)


def test_same_seed_same_bytes_other_seed_other_noise(rig, tmp_path):
    def run(seed, folder):
        c = SyntheticCamera(rig, tmp_path / folder, seed=seed, downscale=8)
        a = c.capture(ZERO, True, 1.0)
        b = c.capture({"S1": 30.0, "S2": 10.0, "S3": 5.0, "S4": 50.0}, False, 2.0)
        return a.read_bytes(), b.read_bytes()

    first, again, other = run(5, "a"), run(5, "b"), run(6, "c")
    assert first == again
    assert first[0] != other[0] and first[1] != other[1]
    assert first[0] != first[1]


def test_numbering_continues_in_a_folder_that_has_frames(rig, tmp_path):
    c1 = SyntheticCamera(rig, tmp_path, seed=1, downscale=8)
    c1.capture(ZERO, True, 0.0)
    c1.capture(ZERO, True, 1.0)
    c2 = SyntheticCamera(rig, tmp_path, seed=1, downscale=8)
    assert c2.capture(ZERO, True, 2.0).name == "DSC_0003.dng"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["DSC_0001.dng", "DSC_0002.dng", "DSC_0003.dng"]


def test_photon_transfer_follows_shot_plus_read_noise(cam):
    """Mean–variance pairs of flat fields (the EMVA 1288 method: the difference of two
    frames cancels the fixed pattern) lie on var = g·mean + σ_read²."""
    p = cam.sensor.params
    green = np.zeros((cam.intrinsics.height, cam.intrinsics.width), bool)
    green[0::2, 1::2] = True
    green[1::2, 0::2] = True
    h, w = green.shape
    centre = np.zeros_like(green)
    centre[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4] = True
    use = green & centre & (cam.sensor.hot_map == 0)
    means, variances = [], []
    for k, exposure in enumerate((0.001, 0.01, 0.05, 0.2, 0.6)):
        a = _raw(cam.capture_target("white", light_alpha_deg=10.0, sim_time_s=k, exposure_s=exposure))
        b = _raw(cam.capture_target("white", light_alpha_deg=10.0, sim_time_s=k + 0.5, exposure_s=exposure))
        means.append(((a + b) / 2 - p.black_level)[use].mean())
        variances.append(np.var((a - b)[use]) / 2)
    means, variances = np.array(means), np.array(variances)
    assert means.max() > 5000  # the curve spans most of the range
    # Rounding to integers adds 1/12 DN² to the read noise.
    predicted = p.gain_dn_per_e * means + p.read_noise_dn**2 + 1 / 12
    np.testing.assert_allclose(variances, predicted, rtol=0.03, atol=0.2)
    slope = np.polyfit(means, variances, 1)[0]
    assert slope == pytest.approx(p.gain_dn_per_e, rel=0.02)


def test_dark_current_doubles_with_temperature_and_grows_with_exposure(cam):
    p = cam.sensor.params
    normal = cam.sensor.hot_map == 0

    def dark(exposure, temperature, t):
        cam.temperature_c = temperature
        try:
            return _raw(cam.capture_dark(sim_time_s=t, exposure_s=exposure)) - p.black_level
        finally:
            cam.temperature_c = 30.0

    base = dark(30.0, 40.0, 0.0)
    longer = dark(60.0, 40.0, 1.0)
    warmer = dark(30.0, 40.0 + p.dark_doubling_c, 2.0)
    expected = p.gain_dn_per_e * p.dark_current(40.0) * 30.0
    assert base[normal].mean() == pytest.approx(expected, rel=0.03)
    assert longer[normal].mean() / base[normal].mean() == pytest.approx(2.0, rel=0.03)
    assert warmer[normal].mean() / base[normal].mean() == pytest.approx(2.0, rel=0.03)

    # Hot pixels: a fixed pattern from the seed, brighter the longer and the warmer. The
    # count above a threshold follows the configured hot-pixel dark currents.
    threshold = 100.0

    def count(exposure, temperature, t):
        img = dark(exposure, temperature, t)
        found = set(np.flatnonzero(img > threshold).tolist())
        mean_dn = p.gain_dn_per_e * cam.sensor.expected_dark_electrons(exposure, temperature)
        predicted = int(np.count_nonzero(mean_dn > threshold))
        return found, predicted

    counts = []
    for k, (exposure, temperature) in enumerate(((0.5, 40.0), (2.0, 40.0), (2.0, 40.0 + 2 * p.dark_doubling_c))):
        found, predicted = count(exposure, temperature, 10.0 + k)
        assert found <= set(cam.sensor.hot_pixels.tolist())
        assert abs(len(found) - predicted) <= 3, (exposure, temperature, len(found), predicted)
        counts.append(len(found))
    assert counts[0] < counts[1] < counts[2]
    again, _ = count(2.0, 40.0, 20.0)
    first, _ = count(2.0, 40.0, 21.0)
    assert len(again ^ first) <= 3  # the same photosites, frame after frame


def test_light_off_frame_is_a_dark_frame(cam):
    p = cam.sensor.params
    on = _raw(cam.capture(ZERO, light_on=True, sim_time_s=0.0)) - p.black_level
    off = _raw(cam.capture(ZERO, light_on=False, sim_time_s=1.0)) - p.black_level
    assert on.mean() > 500
    assert abs(off.mean()) < 1.0


def test_a_warming_body_darkens_later_dark_frames(rig, tmp_path):
    warm = warming_sensor(ambient_c=22.0, rise_c=12.0, tau_s=600.0)
    c = SyntheticCamera(rig, tmp_path, seed=4, downscale=8, temperature_c=warm)
    p = c.sensor.params
    normal = c.sensor.hot_map == 0
    means, temps = [], []
    for t in (0.0, 600.0, 3000.0):
        path = c.capture_dark(sim_time_s=t, exposure_s=30.0)
        temps.append(read_capture_info(path)["simulation"]["temperature_c"])
        means.append((_raw(path) - p.black_level)[normal].mean())
    assert temps[0] == 22.0 and temps[1] == pytest.approx(22.0 + 12.0 * (1 - np.exp(-1))) and temps[2] > 33.9
    for t, m in zip(temps, means):
        assert m == pytest.approx(p.gain_dn_per_e * p.dark_current(t) * 30.0, rel=0.04)
    assert means[0] < means[1] < means[2]
