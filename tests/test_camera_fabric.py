"""The fabric's exact BTF: its properties, and the camera's pictures agreeing with it."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
import rawpy

from btfrig.planning.kinematics import angles
from btfrig.rig import load_rig
from btfrig_sim.camera import Corduroy, CorduroyParams, SyntheticCamera, bonn_direction
from btfrig_sim.camera.targets import WHITE_CARD_ALBEDO


@pytest.fixture(scope="module")
def fabric():
    return Corduroy()


def test_grazing_light_across_the_wales_casts_shadows_along_them_does_not(fabric):
    across = fabric.btf(80, 0, 0, 0, texel_mm=0.2)
    along = fabric.btf(80, 90, 0, 0, texel_mm=0.2)
    dark_across = np.mean(across[..., 1] < 1e-6)
    dark_along = np.mean(along[..., 1] < 1e-6)
    assert dark_across > 0.2, dark_across
    assert dark_along < 0.01, dark_along
    # The shadows follow the wale period: column means repeat every 3 mm (15 texels).
    profile = across[..., 1].mean(axis=0)
    assert np.corrcoef(profile[:-15], profile[15:])[0, 1] > 0.9


def test_highlight_is_anisotropic(fabric):
    # The same pair of directions, once with the plane of incidence across the wales
    # and once along them: an isotropic material would give the same picture.
    across = fabric.btf(45, 0, 45, 180, texel_mm=0.5).mean()
    along = fabric.btf(45, 90, 45, 270, texel_mm=0.5).mean()
    assert abs(across - along) / max(across, along) > 0.2, (across, along)


def test_flat_fabric_brdf_is_reciprocal():
    """Without relief (no shadowing, masking or parallax) BTF/cos θi is the
    Ashikhmin–Shirley BRDF, which is reciprocal: ρ(ωi, ωo) = ρ(ωo, ωi)."""
    flat = Corduroy(CorduroyParams(wale_height_mm=0.0))
    rng = np.random.default_rng(3)
    x, y = rng.uniform(-40, 40, 50), rng.uniform(-40, 40, 50)
    for ti, pi, to, po in ((30, 10, 50, 200), (60, 100, 20, 300), (10, 0, 75, 45)):
        wi, wo = bonn_direction(ti, pi), bonn_direction(to, po)
        f = flat.btf_points(x, y, wi, wo) / wi[2]
        b = flat.btf_points(x, y, wo, wi) / wo[2]
        np.testing.assert_allclose(f, b, rtol=1e-9)


def test_btf_rejects_bad_angles(fabric):
    with pytest.raises(ValueError, match="theta_i"):
        fabric.btf(95, 0, 0, 0)
    with pytest.raises(ValueError, match="texel_mm"):
        fabric.btf(10, 0, 0, 0, texel_mm=0)


def _half_res_rgb(path, black) -> np.ndarray:
    """A demosaic-free camera-RGB image: one RGB value per 2×2 RGGB cell."""
    with rawpy.imread(str(path)) as r:
        raw = r.raw_image_visible.astype(np.float32) - black
    return np.stack([raw[0::2, 0::2], (raw[0::2, 1::2] + raw[1::2, 0::2]) / 2, raw[1::2, 1::2]], axis=-1)


@pytest.mark.parametrize(
    "joints",
    [
        {"S1": 20.0, "S2": 10.0, "S3": 30.0, "S4": 50.0},
        {"S1": -35.0, "S2": 25.0, "S3": 100.0, "S4": 70.0},
    ],
)
def test_rectified_capture_matches_the_ground_truth_btf(rig_path, tmp_path, joints):
    """What the processing pipeline will do, done by hand: divide by a white card at the
    same pose, rectify onto the sample's texel grid through the camera model, and compare
    with `Corduroy.btf` for the directions the kinematics give."""
    rig = load_rig(rig_path)
    cam = SyntheticCamera(rig, tmp_path, seed=9)
    black = cam.sensor.params.black_level
    sample = _half_res_rgb(cam.capture(joints, True, 0.0, exposure_s=1.0), black)
    white = _half_res_rgb(cam.capture_target("white", joint_deg=joints, exposure_s=1.0, sim_time_s=1.0), black)
    wi, wo = cam.sample_directions(joints)
    ratio = sample / white * (WHITE_CARD_ALBEDO / math.pi * wi[2])  # white card: L/E⊥ = 0.9/π cos θi

    texel = 0.5
    n = int(100 / texel)
    x = (np.arange(n) + 0.5) * texel - 50
    y = 50 - (np.arange(n) + 0.5) * texel
    xx, yy = np.meshgrid(x, y)
    uv = cam.project_sample_points(joints, np.column_stack([xx.ravel(), yy.ravel(), np.zeros(xx.size)]))
    # Half-resolution cell (i, j) covers full pixels 2i..2i+1: its centre is 2i + 0.5.
    mx = ((uv[:, 0] - 0.5) / 2).reshape(n, n).astype(np.float32)
    my = ((uv[:, 1] - 0.5) / 2).reshape(n, n).astype(np.float32)
    measured = cv2.remap(ratio.astype(np.float32), mx, my, cv2.INTER_LINEAR)

    (ti, pi), (to, po) = angles(wi), angles(wo)
    truth_srgb = cam.fabric.btf(ti, pi, to, po, texel_mm=texel)
    m = cam.colour.srgb_to_camera
    truth = (truth_srgb @ m.T) / (m @ np.ones(3))  # white-balanced camera RGB, as the ratio is

    inner = (slice(8, -8), slice(8, -8))
    for c in range(3):
        a, b = measured[inner][..., c], truth[inner][..., c]
        assert a.mean() == pytest.approx(b.mean(), rel=0.01), (c, a.mean(), b.mean())
    # Texel by texel (after the camera's own blur of about a texel): the same texture.
    g_meas = cv2.GaussianBlur(measured[..., 1], (0, 0), 1.0)[inner]
    g_true = cv2.GaussianBlur(truth[..., 1].astype(np.float32), (0, 0), 1.0)[inner]
    assert np.corrcoef(g_meas.ravel(), g_true.ravel())[0, 1] > 0.9
    assert np.median(np.abs(g_meas - g_true) / g_true.mean()) < 0.08


def test_horizon_map_shadows_agree_with_marching_towards_the_lamp(fabric):
    """Independent check of the shadow model: march from each surface point towards the
    lamp in fine steps; the point is in shadow when the relief rises above the ray."""
    rng = np.random.default_rng(5)
    x = rng.uniform(-45, 45, 4000)
    theta = rng.uniform(40, 89, 4000)
    phi = rng.uniform(0, 360, 4000)
    wi = np.stack([bonn_direction(t, p) for t, p in zip(theta, phi)])
    s = np.linspace(1e-3, 2 * fabric.params.wale_period_mm, 4000)[None, :]
    horizontal = np.hypot(wi[:, 0], wi[:, 1])[:, None]
    ray_z = fabric.height(x)[:, None] + s * (wi[:, 2:3] / horizontal)
    terrain = fabric.height(x[:, None] + s * (wi[:, 0:1] / horizontal))
    blocked = np.any(terrain > ray_z + 1e-9, axis=1)
    vis = fabric._visibility(x, wi)
    # Away from the 1° penumbra the two agree exactly.
    elevation = np.degrees(np.arctan2(wi[:, 2], np.abs(wi[:, 0])))
    along_x = s * np.abs(wi[:, 0:1]) / horizontal
    with np.errstate(divide="ignore", invalid="ignore"):
        rise = np.where(along_x > 0, (terrain - fabric.height(x)[:, None]) / along_x, -np.inf)
    horizon = np.degrees(np.arctan(np.max(rise, axis=1)))
    clear = np.abs(elevation - horizon) > 1.0
    assert clear.mean() > 0.8
    assert np.array_equal(blocked[clear], vis[clear] < 0.5)
    assert 0.05 < blocked.mean() < 0.95  # the sample covers both cases


def test_view_rays_stop_at_the_first_surface_they_meet(fabric):
    """Masking and parallax: the ray march finds the first intersection with the relief,
    as a brute-force search along each ray does."""
    rng = np.random.default_rng(6)
    n = 800
    x0, y0 = rng.uniform(-45, 45, n), rng.uniform(-45, 45, n)
    wo = np.stack([bonn_direction(t, p) for t, p in zip(rng.uniform(0, 80, n), rng.uniform(0, 360, n))])
    xh, yh = fabric._hit(x0, y0, wo)
    a = fabric.params.wale_height_mm
    s = np.linspace(0, 1, 8001)[None, :] * (a / wo[:, 2:3])  # from the base up to the top of the pile
    z = s * wo[:, 2:3]
    inside = z <= fabric.height(x0[:, None] + s * wo[:, 0:1])
    # The first hit coming from the camera is the largest s still inside the relief.
    last = inside.shape[1] - 1 - np.argmax(inside[:, ::-1], axis=1)
    s_hit = s[np.arange(n), last]
    np.testing.assert_allclose(xh, x0 + s_hit * wo[:, 0], atol=2e-3)
    np.testing.assert_allclose(yh, y0 + s_hit * wo[:, 1], atol=2e-3)
    # And the hit lies on the surface.
    z_hit = (xh - x0) / np.where(np.abs(wo[:, 0]) > 1e-9, wo[:, 0], np.inf) * wo[:, 2]
    on = np.abs(wo[:, 0]) > 0.05
    np.testing.assert_allclose(z_hit[on], fabric.height(xh[on]), atol=2e-3)
