"""`render(btf, scene)`: one frame of a BTF on a scene, linear radiance and its mask.

Per pixel (`geometry`): the fabric-frame light and view directions, the texel position
and mip level. Per pixel the 9 images and weights of the direction interpolation
(`interpolate`). Then, instead of visiting pixels, the renderer visits images: the
(pixel, image, level) taps are sorted by image, and each image's taps are looked up in
its mip atlas (`texture`) with one `cv2.remap` call, so an image that no pixel needs is
never read, and one that many need is read once. Weighted samples are summed per pixel.

Radiance is π · BTF · E / E₀: a white Lambertian surface facing the lamp at the scene's
centre has the value `scene.light_intensity`; E/E₀ falls with the square of the distance
to the point light. Pixels off the surface are 0 and outside the mask.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from btfrig.atomic_file import write_atomic
from btfrig.iqm.display import Display

from .btf import BTF
from .geometry import surface_samples
from .interpolate import DirectionInterpolator
from .scene import Scene
from .texture import AtlasLayout, build_atlas, level_taps, lookup

ATLAS_CACHE_BYTES = 1 << 30  # per source: the 484 pre-scan images at 256² fit (0.6 GB)


@dataclass
class Rendering:
    """A rendered frame: `radiance` float32 (H, W, 3) linear, `mask` bool (H, W)."""

    radiance: np.ndarray
    mask: np.ndarray
    scene: Scene
    irradiance: np.ndarray  # (H, W) float32: E / E₀ of each pixel's point, 0 where unlit or off the surface
    stats: dict = field(default_factory=dict)

    def srgb(self, *, exposure: float = 1.0) -> np.ndarray:
        """8-bit sRGB preview (IEC 61966-2-1) of radiance × `exposure`, clipped at 1."""
        x = np.clip(self.radiance * np.float32(exposure), 0.0, 1.0)
        enc = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
        return (enc * 255 + 0.5).astype(np.uint8)

    def luminance(self, display: Display | None = None) -> np.ndarray:
        """Luminance (H, W) in cd/m² the display shows (btfrig.iqm's model; radiance 1 = white)."""
        display = display or Display(resolution=tuple(self.scene.resolution))
        return display.luminance(np.clip(self.radiance, 0.0, 1.0), data_range=1.0, linear=True)

    def save_png(self, path, *, exposure: float = 1.0) -> None:
        """Write the sRGB preview as a PNG (atomically)."""
        ok, png = cv2.imencode(".png", cv2.cvtColor(self.srgb(exposure=exposure), cv2.COLOR_RGB2BGR))
        if not ok:
            raise OSError(f"{path}: PNG encoding failed")
        write_atomic(path, png.tobytes())


def atlas(btf: BTF, i: int, layout: AtlasLayout) -> np.ndarray:
    """Image `i`'s mip atlas, cached with its source while the cache has room."""
    source, key = btf._source, btf._atlas_key(i)
    hit = source.atlases.get(key)
    if hit is not None:
        return hit
    built = build_atlas(btf.image(i), layout)
    if source.atlas_bytes + built.nbytes <= ATLAS_CACHE_BYTES:
        source.atlases[key] = built
        source.atlas_bytes += built.nbytes
    return built


def interpolator(btf: BTF) -> DirectionInterpolator:
    """The BTF's direction interpolator, made once per BTF object (its directions never change)."""
    found = getattr(btf, "_interpolator", None)
    if found is None:
        found = btf._interpolator = DirectionInterpolator(btf)
    return found


def render(btf: BTF, scene: Scene | None = None) -> Rendering:
    """Render `btf` on `scene` (default: the thesis's sphere section at 1920 × 1080).

    Examples
    --------
    >>> from btfrig.render.btf import from_arrays
    >>> btf = from_arrays(np.full((3, 8, 8, 3), 0.1), [[0, 0], [60, 0], [60, 180]], [[0, 0]] * 3)
    >>> r = render(btf, Scene.sphere(resolution=(64, 48)))
    >>> r.radiance.shape, bool(r.mask[24, 32])
    ((48, 64, 3), True)
    """
    scene = scene or Scene.sphere()
    samples = surface_samples(scene)
    layout = AtlasLayout.for_texture(btf.texture_shape)
    lit = np.nonzero(samples.irradiance > 0)[0]
    images, weights = interpolator(btf).weights(samples.light[lit], samples.view[lit])
    lower, frac = level_taps(samples.lod[lit], layout.top_level)
    col, row = samples.col[lit], samples.row[lit]
    x0, y0 = layout.coordinates(col, row, lower)
    x1, y1 = layout.coordinates(col, row, np.minimum(lower + 1, layout.top_level))

    # Taps sorted by image: tap t is slot t % 9 of pixel t // 9. Each image's taps are one
    # remap per mip level; the samples go back to (pixel, slot) order and are weighted there.
    key = images.ravel().astype(np.int16 if len(btf) < 32768 else np.int32)
    order = np.argsort(key, kind="stable")  # a radix sort for 16-bit keys
    pixel = order // 9
    sorted_images = key[order]
    bounds = np.flatnonzero(sorted_images[1:] != sorted_images[:-1]) + 1
    starts, ends = np.concatenate([[0], bounds]), np.concatenate([bounds, [len(order)]])
    used = weights.ravel()[order] > 0
    tx0, ty0, tx1, ty1 = x0[pixel], y0[pixel], x1[pixel], y1[pixel]
    s0 = np.zeros((len(order), 3), np.float32)
    s1 = np.zeros((len(order), 3), np.float32)
    images_used = 0
    for a, b in zip(starts.tolist(), ends.tolist()):
        if not used[a:b].any():
            continue  # only zero weights: the image is not read
        images_used += 1
        tex = atlas(btf, int(sorted_images[a]), layout)
        lookup(tex, tx0[a:b], ty0[a:b], out=s0[a:b])
        lookup(tex, tx1[a:b], ty1[a:b], out=s1[a:b])
    del tx0, ty0, tx1, ty1, pixel
    unsorted = np.empty_like(s0)
    unsorted[order] = s0
    low = np.einsum("pk,pkc->pc", weights, unsorted.reshape(-1, 9, 3))
    unsorted[order] = s1
    high = np.einsum("pk,pkc->pc", weights, unsorted.reshape(-1, 9, 3))
    total = low + frac[:, None] * (high - low)

    h, w_ = samples.shape
    radiance = np.zeros((h * w_, 3), np.float32)
    radiance[samples.pixels[lit]] = (np.pi * samples.irradiance[lit, None] * total).astype(np.float32)
    irradiance = np.zeros(h * w_, np.float32)
    irradiance[samples.pixels] = samples.irradiance
    stats = {"pixels": int(len(samples.pixels)), "lit": int(len(lit)), "taps": int(len(order)),
             "images_used": images_used, "texture_scale": samples.texture_scale}
    return Rendering(radiance.reshape(h, w_, 3), samples.mask, scene, irradiance.reshape(h, w_), stats)
