"""The straightforward renderer: the same scene model, written as plain NumPy per pixel.

Every pixel's 9 images are gathered from the stacked mip levels of all images by fancy
indexing, the weights from `scipy.spatial.Delaunay.find_simplex` directly. It is what
`renderer.render` is checked against (tests/test_render.py) and measured against
(tests/bench/bench_render.py); it holds every image in memory and is slow.
"""

from __future__ import annotations

import numpy as np

from .btf import BTF
from .geometry import surface_samples
from .interpolate import DirectionInterpolator
from .scene import Scene
from .texture import level_taps, mip_levels


def _bilinear_wrap(stack: np.ndarray, image: np.ndarray, col: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Bilinear samples (P, 3) of stack[image] (N, h, w, 3) at level texel positions, wrapping."""
    h, w = stack.shape[1:3]
    x, y = col - 0.5, row - 0.5
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x0, y0 = x0.astype(np.int64) % w, y0.astype(np.int64) % h
    x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    return ((1 - fy) * ((1 - fx) * stack[image, y0, x0] + fx * stack[image, y0, x1])
            + fy * ((1 - fx) * stack[image, y1, x0] + fx * stack[image, y1, x1]))


def render_reference(btf: BTF, scene: Scene | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(radiance (H, W, 3) float32, mask (H, W)) of `btf` on `scene`, the plain way."""
    scene = scene or Scene.sphere()
    s = surface_samples(scene)
    interp = DirectionInterpolator(btf)
    for tri in [interp.views, *interp.lights]:
        tri.use_grid = False  # the plain way: find_simplex for every point
    lit = np.nonzero(s.irradiance > 0)[0]
    images, weights = interp.weights(s.light[lit], s.view[lit])
    pyramids = [mip_levels(btf.image(i)) for i in range(len(btf))]
    stacks = [np.stack([p[k] for p in pyramids]) for k in range(len(pyramids[0]))]
    top = len(stacks) - 1
    lower, frac = level_taps(s.lod[lit], top)
    total = np.zeros((len(lit), 3))
    h0, w0 = btf.texture_shape
    for level in np.unique(lower):
        rows = np.nonzero(lower == level)[0]
        for lv, lw in ((level, 1 - frac[rows]), (min(level + 1, top), frac[rows])):
            scale_c, scale_r = stacks[lv].shape[2] / w0, stacks[lv].shape[1] / h0
            for k in range(9):
                total[rows] += (weights[rows, k] * lw)[:, None] * _bilinear_wrap(
                    stacks[lv], images[rows, k], s.col[lit][rows] * scale_c, s.row[lit][rows] * scale_r)
    h, w = s.shape
    radiance = np.zeros((h * w, 3), np.float32)
    radiance[s.pixels[lit]] = np.pi * s.irradiance[lit, None] * total
    return radiance.reshape(h, w, 3), s.mask
