"""The BTF renderer on arrays with known answers: weights, hull clamping, constants,
mip levels against aliasing, the fast path against the plain reference, the readers."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from btfrig.errors import ConfigError
from btfrig.planning.schemes import named_scheme
from btfrig.render import RenderError, Scene, from_arrays, load_scene, open_btf, render, resample
from btfrig.render.directions import bonn_angles, unit_vectors
from btfrig.render.interpolate import DirectionInterpolator, HemisphereTriangulation
from btfrig.render.reference import render_reference

SMALL = (192, 108)


def product_dirs(light: str, view: str) -> tuple[np.ndarray, np.ndarray]:
    lights, views = named_scheme(light).directions, named_scheme(view).directions
    return np.repeat(lights, len(views), axis=0), np.tile(views, (len(lights), 1))


def random_hemisphere(n: int, seed: int, max_theta: float = 90.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    theta = np.degrees(np.arccos(rng.uniform(np.cos(np.radians(max_theta)), 1.0, n)))
    return unit_vectors(np.stack([theta, rng.uniform(0, 360, n)], axis=1))


def test_weights_sum_to_one_and_reproduce_the_captured_directions():
    light, view = product_dirs("azari22", "azari22")
    interp = DirectionInterpolator(from_arrays(np.zeros((len(light), 2, 2, 3)), light, view))
    images, weights = interp.weights(random_hemisphere(5000, 1), random_hemisphere(5000, 2))
    assert np.allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    assert weights.min() >= 0
    # The images a pixel blends (weight > 0) are distinct: unused slots get unique negative labels.
    labelled = np.where(weights > 0, images, -1 - np.arange(9)[None, :])
    ordered = np.sort(labelled, axis=1)
    assert not np.any(ordered[:, 1:] == ordered[:, :-1])
    # At a captured pair, all the weight is on that image.
    pick = np.array([0, 37, 250, 483])
    images, weights = interp.weights(unit_vectors(light[pick]), unit_vectors(view[pick]))
    best = images[np.arange(len(pick)), weights.argmax(axis=1)]
    assert best.tolist() == pick.tolist() and np.allclose(weights.max(axis=1), 1.0, atol=1e-6)


def test_barycentric_weights_interpolate_linearly_inside_a_triangle():
    dirs = unit_vectors([[0, 0], [30, 0], [30, 90], [30, 180], [30, 270]])
    tri = HemisphereTriangulation(dirs)
    q = unit_vectors([[15, 45]])
    idx, w = tri.weights(q)
    from btfrig.render.directions import azimuthal_map
    # The weights rebuild the query's position on the map: they are its barycentric coordinates.
    assert np.allclose((w[0, :, None] * azimuthal_map(dirs)[idx[0]]).sum(0), azimuthal_map(q)[0], atol=1e-6)
    assert set(idx[0][w[0] > 1e-6].tolist()) == {0, 1, 2}


def test_a_direction_outside_the_hull_is_clamped_to_the_hull_edge():
    light, view = product_dirs("azari22", "azari22")
    tri = HemisphereTriangulation(unit_vectors(named_scheme("azari22").directions))
    # θ beyond the outer ring (75°): the weights equal those of the point on the ring's chord, on two vertices.
    outside = unit_vectors([[85.0, 30.0], [89.0, 30.0]])
    idx, w = tri.weights(outside)
    assert np.allclose(w.sum(1), 1)
    assert all((row > 1e-6).sum() <= 2 for row in w)
    ring = np.nonzero(named_scheme("azari22").directions[:, 0] == 75)[0]
    assert set(idx[0][w[0] > 1e-6].tolist()) <= set(ring.tolist())
    # Radially further out along the same φ: the same nearest edge point, the same weights.
    assert np.allclose(np.sort(w[0]), np.sort(w[1]), atol=0.02)
    inside_edge = unit_vectors([[74.0, 30.0]])
    idx_in, w_in = tri.weights(inside_edge)
    assert (w_in > 1e-6).sum() >= 2


def test_a_btf_of_constant_images_renders_that_constant_on_the_mask():
    light, view = product_dirs("filipA", "filipA")
    constant = np.array([0.05, 0.1, 0.2], np.float32)
    btf = from_arrays(np.broadcast_to(constant, (len(light), 32, 32, 3)), light, view)
    for scene in (Scene.sphere(resolution=SMALL), Scene.patch(resolution=SMALL)):
        frame = render(btf, scene)
        lit = frame.mask & (frame.irradiance > 0)
        assert lit.sum() > 0.2 * lit.size
        btf_values = frame.radiance[lit] / (np.pi * frame.irradiance[lit, None])
        assert np.allclose(btf_values, constant, rtol=1e-5)
        assert np.all(frame.radiance[~frame.mask] == 0)


def test_mip_levels_keep_a_minified_texture_from_aliasing():
    # A one-texel checkerboard: its mean is 0.5; at strong minification an unfiltered lookup aliases.
    checker = ((np.indices((64, 64)).sum(0) % 2).astype(np.float32))[..., None].repeat(3, 2)
    btf = from_arrays(checker[None], [[45, 0]], [[0, 0]])
    scene = Scene.patch(resolution=(320, 180), texture_scale=400.0)  # ~ 10 texels per pixel far away
    frame = render(btf, scene)
    value = frame.radiance[..., 1] / np.maximum(np.pi * frame.irradiance, 1e-12)
    far = frame.mask & (np.arange(180)[:, None] < 60)
    assert far.sum() > 1000
    assert abs(value[far].mean() - 0.5) < 0.02 and value[far].std() < 0.02
    # Magnified (one texel over several pixels) the checker is still there.
    near = render(btf, Scene.patch(resolution=(320, 180), texture_scale=10.0))
    near_value = near.radiance[..., 1] / np.maximum(np.pi * near.irradiance, 1e-12)
    bottom = near.mask & (np.arange(180)[:, None] > 120)
    assert near_value[bottom].std() > 0.12  # a bilinear checker magnified: the product of two triangle waves (std 1/6)


def test_the_fast_renderer_agrees_with_the_plain_reference():
    light, view = product_dirs("azari22", "filipA")
    rng = np.random.default_rng(3)
    btf = from_arrays(rng.random((len(light), 32, 32, 3)).astype(np.float32) * 0.3, light, view)
    for scene in (Scene.sphere(resolution=SMALL), Scene.patch(resolution=SMALL, orientation_deg=30)):
        fast = render(btf, scene)
        ref, mask = render_reference(btf, scene)
        assert np.array_equal(fast.mask, mask)
        # OpenCV 5's remap interpolates float32 positions exactly: only float32 rounding differs.
        assert np.abs(fast.radiance - ref).max() < 1e-4 * ref.max()


def test_resample_interpolates_at_new_directions_and_keeps_captured_ones():
    light, view = product_dirs("azari22", "filipA")
    rng = np.random.default_rng(4)
    btf = from_arrays(rng.random((len(light), 8, 8, 3)).astype(np.float32), light, view)
    same = resample(btf, light[:5], view[:5])
    assert all(np.allclose(same.image(k), btf.image(k), atol=1e-6) for k in range(5))
    new = resample(btf, [[20.0, 10.0]], [[0.0, 0.0]])
    images, weights = DirectionInterpolator(btf).weights(unit_vectors([[20.0, 10.0]]), unit_vectors([[0, 0]]))
    expected = sum(w * btf.image(i) for i, w in zip(images[0], weights[0]))
    assert np.allclose(new.image(0), expected, atol=1e-6)
    assert new.light_dirs.tolist() == [[20.0, 10.0]]


def test_subset_downsampled_and_pairs():
    light, view = product_dirs("filipA", "filipA")
    images = np.random.default_rng(5).random((len(light), 16, 16, 3)).astype(np.float32)
    btf = from_arrays(images, light, view)
    sub = btf.subset([3, 7])
    assert np.array_equal(sub.image(1), images[7]) and sub.pairs()[0] == (tuple(light[3]), tuple(view[3]))
    half = btf.downsampled(2)
    assert half.texture_shape == (8, 8)
    assert np.allclose(half.image(2), images[2].reshape(8, 2, 8, 2, 3).mean(axis=(1, 3)), atol=1e-6)
    assert half.subset([2]).image(0).shape == (8, 8, 3)
    with pytest.raises(RenderError, match="downsample"):
        btf.downsampled(3)


def test_bonn_angles_round_trip():
    a = np.array([[0.0, 0.0], [15.0, 120.0], [75.0, 359.0]])
    assert np.allclose(bonn_angles(unit_vectors(a)), a)


def test_a_scene_that_misses_the_sample_is_refused_in_one_line(tmp_path):
    btf = from_arrays(np.ones((1, 4, 4, 3)), [[0, 0]], [[0, 0]])
    with pytest.raises(RenderError, match="misses the sphere"):
        render(btf, Scene.sphere(resolution=SMALL, look_at=(10.0, 0.0, 0.0)))
    bad = tmp_path / "scene.yaml"
    bad.write_text("shape: patch\nfov_deg: 400\n")
    with pytest.raises(ConfigError, match=r"scene.yaml:2: fov_deg"):
        load_scene(bad)
    good = tmp_path / "ok.yaml"
    good.write_text("shape: patch\nresolution: [320, 180]\n")
    scene = load_scene(good)
    assert scene.camera == Scene.patch().camera and scene.resolution == (320, 180)
    assert Scene.model_validate(scene.model_dump()) == scene


def test_unprocessed_captures_are_refused(tmp_path):
    import zarr

    root = zarr.open_group(str(tmp_path / "textures.zarr"), mode="w")
    root.create_array("tiles", shape=(2, 4, 4, 3), chunks=(1, 4, 4, 3), dtype="float16", fill_value=0)
    root.create_array("angles_deg", data=np.zeros((2, 4)))
    root.create_array("processed", data=np.array([1, 0], np.uint8))
    with pytest.raises(RenderError, match="1 of 2 captures are unprocessed"):
        open_btf(tmp_path)
    with pytest.raises(RenderError, match="no textures.zarr"):
        open_btf(tmp_path / "nothing")


def test_our_ubo2003_zip_reads_back(tmp_path):
    import cv2

    from btfrig.processing.exports import srgb8, ubo_name

    rng = np.random.default_rng(6)
    angles = [(0, 0, 15, 0), (30, 90, 45, 180)]
    # Smooth images: JPEG's chroma subsampling would blur per-texel colour noise.
    ramp = np.linspace(0.5, 1.0, 16, dtype=np.float32)[None, :, None]
    images = (rng.uniform(0.05, 0.3, (2, 1, 1, 3)) * ramp).astype(np.float32)
    with zipfile.ZipFile(tmp_path / "ubo.zip", "w") as z:
        for k, (img, a) in enumerate(zip(images, angles)):
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(srgb8(img), cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 100])
            z.writestr(ubo_name(k, a), jpg.tobytes())
    btf = open_btf(tmp_path / "ubo.zip")
    assert btf.light_dirs.tolist() == [[0, 0], [30, 90]] and btf.view_dirs.tolist() == [[15, 0], [45, 180]]
    assert np.allclose(btf.image(1), images[1], rtol=0.03, atol=0.002)


@pytest.mark.parametrize("name", ["directions", "btf", "interpolate", "texture", "renderer"])
def test_the_docstring_examples_run(name):
    import doctest
    import importlib

    module = importlib.import_module(f"btfrig.render.{name}")
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    assert result.attempted > 0 and result.failed == 0, f"{name}: {result.failed} of {result.attempted} failed"
