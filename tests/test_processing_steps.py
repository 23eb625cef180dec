"""Processing steps on small synthetic frames: RAW decode, dark frames, flat field, tiling."""

from __future__ import annotations

import doctest
import importlib
import math

import cv2
import numpy as np
import pytest

from btfrig.processing.dark import master_dark, repair_hot_pixels, subtract_dark
from btfrig.processing.errors import CalibrationRefused, NotARawError
from btfrig.processing.flat import fit_flat_field
from btfrig.processing.raw import decode_linear, demosaic, read_exposure_s, read_mosaic
from btfrig.processing.registration import marker_centre, tileable

from .processing_sim import camera

MODULES = ("raw", "dark", "flat", "registration", "colour", "geometry")


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(f"btfrig.processing.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


@pytest.fixture(scope="module")
def cam(tmp_path_factory):
    return camera(tmp_path_factory.mktemp("frames"), downscale=8, seed=3, temperature_c=25.0)


def test_fast_demosaic_matches_rawpys_linear_development(cam):
    path = cam.capture({"S1": 0, "S2": 0, "S3": 0, "S4": 30}, True, 1.0)
    m = read_mosaic(path)
    assert m.white_dn == 15520 - 600 and m.pattern.tolist() == [[0, 1], [1, 2]]
    ours = demosaic(m.data, m.pattern)
    ref = decode_linear(path) * m.white_dn
    inner = (slice(4, -4), slice(4, -4))
    assert np.mean(np.abs(ours[inner] - ref[inner])) < 1.0  # DN, of a 0..14920 range
    window = demosaic(m.data, m.pattern, rows=slice(101, 301), cols=slice(201, 401))
    np.testing.assert_array_equal(window, ours[101:301, 201:401])
    assert read_exposure_s(path) == pytest.approx(0.5)


def test_a_file_that_is_not_a_raw_is_a_clear_error(tmp_path):
    bad = tmp_path / "capture-00003.dng"
    bad.write_bytes(b"this is not a raw file" * 100)
    with pytest.raises(NotARawError, match="capture-00003.dng: not a camera RAW"):
        read_mosaic(bad)
    with pytest.raises(NotARawError, match="missing.dng: no such file"):
        read_mosaic(tmp_path / "missing.dng")


def test_entropy_scaled_dark_beats_plain_subtraction_on_warmer_longer_frames(tmp_path):
    cam = camera(tmp_path, downscale=8, seed=3, temperature_c=25.0)
    darks = [read_mosaic(cam.capture_dark(float(k), exposure_s=0.5)).data for k in range(4)]
    master = master_dark(darks, exposure_s=0.5)
    assert master.hot.sum() > 20
    cam.temperature_c = 37.0  # +12 °C: dark current x4; and twice the exposure: K = 8
    try:
        frame = read_mosaic(cam.capture_dark(10.0, exposure_s=1.0)).data
        lit = read_mosaic(cam.capture_target("white", sim_time_s=11.0, exposure_s=0.25)).data
    finally:
        cam.temperature_c = 25.0
    cleaned, k = subtract_dark(frame, master)
    assert k == pytest.approx(8.0, rel=0.1)
    plain = frame - master.data
    hot = master.hot
    # A lens-capped frame should clean to zero: compare the residue at the hot pixels.
    assert np.sqrt(np.mean(cleaned[hot] ** 2)) < 0.2 * np.sqrt(np.mean(plain[hot] ** 2))
    # On a lit frame (a white card, 0.25 s: K = 2), the entropy still finds the scale.
    cleaned_lit, k_lit = subtract_dark(lit, master)
    assert k_lit == pytest.approx(2.0, rel=0.3)  # the scene's shot noise blurs the minimum
    ref = repair_hot_pixels(cleaned_lit, hot)  # the neighbours' level: what the card shows there
    assert np.sqrt(np.mean((cleaned_lit[hot] - ref[hot]) ** 2)) < np.sqrt(np.mean((lit[hot] - master.data[hot] - ref[hot]) ** 2))


def test_flat_field_recovers_the_lens_fall_off(cam):
    path = cam.capture_target("white", sim_time_s=20.0)
    m = read_mosaic(path)
    flat = fit_flat_field(demosaic(m.data, m.pattern), white_dn=m.white_dn)
    # The synthetic lens has cos⁴ fall-off: 0.92 at the frame corner, relative to the centre.
    corner = float(flat.gain(0, 0)[1])
    assert corner == pytest.approx(0.92, abs=0.01)
    assert flat.rms_residual < 0.01


def test_flat_field_refuses_a_card_that_is_not_uniform():
    img = np.ones((200, 300, 3)) * 1000
    img[:, 150:] *= 0.5  # half the card in shadow
    with pytest.raises(CalibrationRefused, match="not uniform enough"):
        fit_flat_field(img, order=2)


def test_marker_centre_is_the_diagonals_intersection():
    square = np.array([[10, 10], [30, 12], [28, 30], [9, 28]], float)
    c = marker_centre(square)

    def cross(a, b):
        return a[0] * b[1] - a[1] * b[0]

    d1 = cross(square[2] - square[0], c - square[0])
    d2 = cross(square[3] - square[1], c - square[1])
    assert abs(d1) < 1e-9 and abs(d2) < 1e-9


def test_tileable_texture_has_no_seam():
    rng = np.random.default_rng(0)
    tex = rng.random((1024, 1024, 3)).astype(np.float32)
    import cv2

    tex = cv2.GaussianBlur(tex, (0, 0), 6)  # a smooth texture: neighbours are alike
    tile = tileable(tex)
    inner = np.mean(np.abs(np.diff(tile, axis=1)))
    seam_x = np.mean(np.abs(tile[:, 0] - tile[:, -1]))
    seam_y = np.mean(np.abs(tile[0] - tile[-1]))
    plain = cv2.resize(tex[237:787, 237:787], (256, 256), interpolation=cv2.INTER_AREA)
    assert seam_x < 2 * inner and seam_y < 2 * inner
    assert np.mean(np.abs(plain[:, 0] - plain[:, -1])) > 5 * inner  # without blending there is one


def test_calibrate_names_what_is_missing(tmp_path, capsys):
    from btfrig.cli import main
    from btfrig.errors import BtfrigError

    (tmp_path / "frames" / "charuco").mkdir(parents=True)
    with pytest.raises(BtfrigError, match=r"charuco: no frames"):
        main(["calibrate", "geometry", "--frames", str(tmp_path / "frames"), "--out", str(tmp_path / "cal")])
    with pytest.raises(BtfrigError, match=r"flat.json: missing.*calibrate flat"):
        main(["calibrate", "colour", "--frames", str(tmp_path / "frames"), "--out", str(tmp_path / "cal")])
    assert not (tmp_path / "cal").exists() or not any((tmp_path / "cal").iterdir())


def test_calibrate_dark_writes_the_part_and_its_figures(tmp_path, capsys):
    import json

    from btfrig.cli import main
    from btfrig.processing.calibration import read_master_dark

    cam = camera(tmp_path / "frames" / "dark", downscale=8, seed=2)
    for k in range(2):
        cam.capture_dark(float(k))
    assert main(["calibrate", "dark", "--frames", str(tmp_path / "frames"), "--out", str(tmp_path / "cal"), "--json"]) == 0
    figures = json.loads(capsys.readouterr().out)
    assert figures["frames"] == 2 and figures["hot_pixels"] > 0
    dark = read_master_dark(tmp_path / "cal" / "dark.npz")
    assert dark.hot.sum() == figures["hot_pixels"]
    assert "dark" in (tmp_path / "cal" / "calibration.yaml").read_text()


def test_process_and_export_refuse_a_folder_that_is_not_a_dataset(tmp_path, capsys):
    from btfrig.cli import main
    from btfrig.errors import BtfrigError

    # `btfrig process` says what is wrong in one line and exits 1 (no traceback).
    assert main(["process", str(tmp_path)]) == 1
    assert "never processed before; give --calibration" in capsys.readouterr().err
    with pytest.raises(BtfrigError, match="no textures.zarr; run `btfrig process"):
        main(["export", str(tmp_path), "--format", "npz", "-o", str(tmp_path / "x.npz"), "--quiet"])


def _true_geometry(cam):
    from btfrig.processing.geometry import GeometryCalibration

    rvec, tvec = cam.pose.rvec_tvec
    return GeometryCalibration(cam.camera_matrix, cam.dist_coeffs, cam.intrinsics.width, cam.intrinsics.height, 0.0, 0,
                               1.0, world_to_camera_rvec=np.asarray(rvec).ravel(), world_to_camera_tvec=np.asarray(tvec).ravel())


@pytest.mark.parametrize("joints", [{"S1": 0.0, "S2": 0.0, "S3": 0.0, "S4": 75.0},  # edges along the pixel rows
                                    {"S1": 20.0, "S2": -15.0, "S3": 30.0, "S4": 60.0}])
def test_holder_fit_brings_a_start_a_texel_off_to_a_small_fraction_of_one(cam, joints):
    from btfrig.planning.kinematics import sample_rotation
    from btfrig.processing.accuracy import registration_error_texels
    from btfrig.processing.frame import refine_with_holder
    from btfrig.processing.registration import HolderMarkers, homography_from_pose, pose_from_kinematics
    from btfrig.rig import load_rig

    from .processing_sim import RIG_FILE

    rig = load_rig(RIG_FILE)
    geo = _true_geometry(cam)
    frame = read_mosaic(cam.capture(joints, True, 5.0))
    true_h = homography_from_pose(geo, *pose_from_kinematics(geo, sample_rotation(rig, joints)))
    g = np.linspace(-48, 48, 9)
    pts = np.column_stack([a.ravel() for a in np.meshgrid(g, g)])
    true_px = cam.project_sample_points(joints, np.column_stack([pts, np.zeros(len(pts))]))
    assert np.sqrt(np.mean(registration_error_texels(true_px, pts, true_h, geo) ** 2)) < 0.01  # the pose is exact here
    # Start from a pose 0.05° off in tilt and 0.1 mm off sideways: about a texel at this view.
    tilt = cv2.Rodrigues(np.array([math.radians(0.05), 0.0, 0.0]))[0]
    start = homography_from_pose(geo, *pose_from_kinematics(geo, tilt @ sample_rotation(rig, joints)))
    start = np.array([[1, 0, 0.4], [0, 1, 0], [0, 0, 1.0]]) @ start
    before = np.sqrt(np.mean(registration_error_texels(true_px, pts, start, geo) ** 2))
    info = {}
    fitted = refine_with_holder(frame, start, geo, HolderMarkers.from_rig(rig), tuple(rig.sample.size_mm), info)
    after = np.sqrt(np.mean(registration_error_texels(true_px, pts, fitted, geo) ** 2))
    assert before > 0.5, before
    assert after < 0.1, (before, after, info)
    assert info["holder_fit"]["converged"] and info["holder_fit"]["residual"] < 0.1


def test_holder_fit_keeps_the_start_when_the_model_does_not_match(cam):
    from btfrig.planning.kinematics import sample_rotation
    from btfrig.processing.frame import refine_with_holder
    from btfrig.processing.registration import HolderMarkers, homography_from_pose, pose_from_kinematics
    from btfrig.rig import load_rig

    from .processing_sim import RIG_FILE

    rig = load_rig(RIG_FILE)
    geo = _true_geometry(cam)
    joints = {"S1": 0.0, "S2": 0.0, "S3": 0.0, "S4": 30.0}
    frame = read_mosaic(cam.capture_target("white", sim_time_s=7.0))  # a white card: no holder to fit
    start = homography_from_pose(geo, *pose_from_kinematics(geo, sample_rotation(rig, joints)))
    info = {}
    assert refine_with_holder(frame, start, geo, HolderMarkers.from_rig(rig), tuple(rig.sample.size_mm), info) is start
    assert info["holder_fit"]["residual"] > 0.2 or not info["holder_fit"]["converged"]
