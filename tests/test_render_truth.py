"""The renderer against the synthetic fabric's exact BTF (`btfrig sim truth`).

The truth of a product is written by the simulator from its material model; the
renderer reads it like any dataset. The exact image of a scene is the material model
evaluated at every pixel's own texel position and directions (`truth_points`).
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from btfrig.planning.schemes import product
from btfrig.render import Scene, open_btf, render
from btfrig.render.geometry import default_texture_scale, surface_samples
from btfrig_sim.camera.fabric import Corduroy, CorduroyParams
from btfrig_sim.truth import TileGeometry, truth_points, write_truth

SIZE = 64
# Half a texel per pixel at the centre: most of the sphere is magnified, so no mip level blurs it.
SCENE = Scene.sphere(resolution=(240, 135), texture_scale=0.5 * default_texture_scale(Scene.sphere(resolution=(240, 135))))


@pytest.fixture(scope="module")
def truths(tmp_path_factory):
    root = tmp_path_factory.mktemp("truth")
    out = {}
    for name, spec in (("prescan", "azari22:azari22"), ("btf-a", "filipA:filipA")):
        out[name] = write_truth(root / name, product(spec).pairs(), size=SIZE, product=spec)
    return out


def exact_frame(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """(radiance, level-0 flags): the truth at every pixel's own directions, looked up like the renderer does.

    The four texels around the pixel's texel position are evaluated by the material model at the
    pixel's exact light and view directions and blended bilinearly: only the direction
    interpolation separates this from a render of a BTF.
    """
    s = surface_samples(scene)
    lit = np.nonzero(s.irradiance > 0)[0]
    fabric = Corduroy.shared(CorduroyParams())
    geometry = TileGeometry(SIZE, fabric.params.size_mm[0])
    x, y = s.col[lit] - 0.5, s.row[lit] - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    value = np.zeros((len(lit), 3))
    for dx, dy, w in ((0, 0, (1 - fx) * (1 - fy)), (1, 0, fx * (1 - fy)), (0, 1, (1 - fx) * fy), (1, 1, fx * fy)):
        value += w[:, None] * truth_points(fabric, geometry, x0 + dx + 0.5, y0 + dy + 0.5, s.light[lit], s.view[lit])
    radiance = np.zeros((s.shape[0] * s.shape[1], 3))
    radiance[s.pixels[lit]] = np.pi * s.irradiance[lit, None] * value
    level0 = np.zeros(s.shape[0] * s.shape[1], bool)
    level0[s.pixels[lit]] = s.lod[lit] <= 0  # where no mip filtering blurs the render
    return radiance.reshape(*s.shape, 3), level0.reshape(s.shape)


def test_the_prescan_reproduces_the_exact_render_closer_than_btf_a(truths):
    exact, level0 = exact_frame(SCENE)
    assert level0.sum() > 3000
    errors = {}
    for name, path in truths.items():
        frame = render(open_btf(path), SCENE)
        errors[name] = float(np.sqrt(np.mean((frame.radiance[level0] - exact[level0]) ** 2)))
    scale = float(np.sqrt(np.mean(exact[level0] ** 2)))
    assert errors["prescan"] < 0.8 * errors["btf-a"], errors
    assert errors["prescan"] < 0.25 * scale, (errors, scale)


def test_the_truth_tiles_are_the_material_model_at_texel_centres_and_tile(truths):
    btf = open_btf(truths["prescan"])
    fabric = Corduroy.shared(CorduroyParams())
    geometry = TileGeometry(SIZE, fabric.params.size_mm[0])
    k = 200
    tile = btf.image(k)
    wi, wo = btf.light_unit[k], btf.view_unit[k]
    rows, cols = np.mgrid[0:SIZE, 0:SIZE]
    direct = truth_points(fabric, geometry, cols.ravel() + 0.5, rows.ravel() + 0.5, wi, wo).reshape(SIZE, SIZE, 3)
    assert np.allclose(tile, direct, rtol=2e-3, atol=1e-4)  # float16 in the store
    # Seamless: the step from the last column to the first is like any step between neighbours.
    inner = np.abs(np.diff(tile, axis=1)).mean()
    seam = np.abs(tile[:, 0] - tile[:, -1]).mean()
    assert seam < 2 * inner
    assert np.allclose(btf.light_dirs[k], product("azari22:azari22").pairs()[k, :2])


def test_btfrig_sim_truth_writes_a_new_folder_and_refuses_an_existing_one(tmp_path):
    out = tmp_path / "t"
    cmd = [sys.executable, "-m", "btfrig.cli", "sim", "truth", "--scheme", "filipA:filipA", "--size", "16",
           "--texture-size", "16", "--out", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert len(open_btf(out)) == 121 and open_btf(out, component="textures").texture_shape == (16, 16)
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 1 and again.stderr.count("\n") == 1 and "exists" in again.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t"]  # no partial folder left behind


def test_our_ubo2003_export_of_a_dataset_reads_back_as_the_same_btf(tmp_path):
    """Round trip: a truth folder in a plan's capture order, exported by processing, read by the renderer."""
    from btfrig.planning.plan_file import load_plan
    from btfrig.processing.exports import export_ubo2003, srgb8
    from tests.processing_sim import make_plan

    folder = tmp_path / "plan"
    folder.mkdir()
    plan_file = make_plan(folder, "filipA:filipA")
    requested = np.array([c.requested.as_tuple() for c in load_plan(plan_file).captures])
    truth = write_truth(tmp_path / "truth", requested, size=32)
    (truth / "plan.yaml").write_bytes(plan_file.read_bytes())
    export_ubo2003(truth, tmp_path / "ubo.zip")
    original, exported = open_btf(truth), open_btf(tmp_path / "ubo.zip")
    assert len(exported) == len(original) == 121
    # The zip names the requested angles in integer degrees; match the images by them.
    key = {tuple(np.round(np.hstack(p)).astype(int) % [1000, 360, 1000, 360]): k for k, p in enumerate(original.pairs())}
    for k in (0, 40, 120):
        j = key[tuple(np.round(np.hstack(exported.pairs()[k])).astype(int))]
        a, b = srgb8(original.image(j)).astype(float), srgb8(exported.image(k)).astype(float)
        # 8-bit sRGB JPEG (quality 95) of π·BTF: a few code values; JPEG rings at the shadowed grooves ...
        assert np.abs(a - b).mean() < 6.0
        # ... far less than between two different captures.
        other = srgb8(original.image((j + len(original) // 2) % len(original))).astype(float)
        assert np.abs(other - b).mean() > 2 * np.abs(a - b).mean()
