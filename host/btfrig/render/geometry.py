"""Per pixel: the surface point, its local frame, the directions in the sample's frame,
the texel position and the texture's footprint (for the mip level).

The camera is a pinhole; a pixel's ray passes through its centre. The fabric lies on
the surface with its x axis along the surface's u direction turned by the scene's
`orientation_deg` about the normal, its y axis completing a right-handed frame with the
normal (so φ counts counter-clockwise seen from above the fabric, as in the store).

Texel coordinates are continuous, in level-0 texels, unwrapped: column along the
fabric's x, row against its y (row 0 of a texture is the sample's +y edge,
docs/processing.md). The footprint is from ray differentials (Igehy, "Tracing ray
differentials", SIGGRAPH 1999): the rays of the next pixel to the right and below are
cut with the tangent plane at the hit point.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from .errors import RenderError
from .scene import Scene


@dataclass
class SurfaceSamples:
    """What the renderer needs of each pixel on the surface (P of them)."""

    shape: tuple[int, int]  # (H, W) of the image
    pixels: np.ndarray  # (P,) flat pixel indices, row-major
    light: np.ndarray  # (P, 3) unit ωi in the fabric's frame
    view: np.ndarray  # (P, 3) unit ωo in the fabric's frame
    col: np.ndarray  # (P,) texel column (level 0, unwrapped)
    row: np.ndarray  # (P,) texel row
    lod: np.ndarray  # (P,) log2 of the footprint in texels per pixel
    irradiance: np.ndarray  # (P,) light reaching the point relative to the scene's centre, 0 if unlit
    texture_scale: float  # texels per scene unit

    @property
    def mask(self) -> np.ndarray:
        m = np.zeros(self.shape[0] * self.shape[1], bool)
        m[self.pixels] = True
        return m.reshape(self.shape)


def _camera(scene: Scene):
    cam = np.asarray(scene.camera, float)
    f = np.asarray(scene.look_at, float) - cam
    f /= np.linalg.norm(f)
    r = np.cross(f, scene.up)
    r /= np.linalg.norm(r)
    up = np.cross(r, f)
    w, h = scene.resolution
    pitch = 2 * math.tan(math.radians(scene.fov_deg) / 2) / h  # image-plane units per pixel at distance 1
    return cam, f, r, up, pitch


def _rays(scene: Scene, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Unnormalised ray directions through continuous pixel positions (x, y) (centre at k + 0.5)."""
    cam, f, r, up, pitch = _camera(scene)
    w, h = scene.resolution
    return f + ((x - w / 2) * pitch)[:, None] * r - ((y - h / 2) * pitch)[:, None] * up


def _intersect(scene: Scene, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(hit (P,) bool, ray parameter (P,)) of rays d from the camera with the surface."""
    cam = np.asarray(scene.camera, float)
    if scene.shape == "patch":
        dz = d[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(dz < 0, -cam[2] / dz, 0.0)
        px, py = cam[0] + t * d[:, 0], cam[1] + t * d[:, 1]
        return (dz < 0) & (np.abs(px) <= scene.radius) & (np.abs(py) <= scene.radius), t
    a = np.einsum("ij,ij->i", d, d)
    b = 2 * d @ cam
    disc = b * b - 4 * a * (cam @ cam - scene.radius ** 2)
    t = (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a)
    axis = cam / np.linalg.norm(cam)
    nz = (cam @ axis + t * (d @ axis)) / scene.radius  # cosine of the point's angle from the axis
    return (disc > 0) & (t > 0) & (nz >= math.cos(math.radians(scene.section_deg))), t


def _surface(scene: Scene, d: np.ndarray, t: np.ndarray):
    """(P, n, u, v, s, t, stretch) at the hits: s, t in scene units along u, v.

    `stretch` is ds per unit length along u (the sphere's longitude shrinks towards the poles).
    """
    cam = np.asarray(scene.camera, float)
    p = cam + t[:, None] * d
    if scene.shape == "patch":
        n = np.broadcast_to([0.0, 0.0, 1.0], p.shape)
        u = np.broadcast_to([1.0, 0.0, 0.0], p.shape)
        v = np.broadcast_to([0.0, 1.0, 0.0], p.shape)
        return p, n, u, v, p[:, 0], p[:, 1], np.ones(len(p))
    n = p / scene.radius
    # The sphere's own frame: z' towards the camera, y' the scene's up made orthogonal to it.
    ez = cam / np.linalg.norm(cam)
    ey = np.asarray(scene.up, float) - (np.asarray(scene.up, float) @ ez) * ez
    ey /= np.linalg.norm(ey)
    ex = np.cross(ey, ez)
    lon = np.arctan2(n @ ex, n @ ez)
    lat = np.arcsin(np.clip(n @ ey, -1.0, 1.0))
    u = np.cos(lon)[:, None] * ex - np.sin(lon)[:, None] * ez
    v = np.cross(n, u)
    stretch = 1 / np.maximum(np.cos(lat), 1e-6)
    return p, n, u, v, scene.radius * lon, scene.radius * lat, stretch


def _footprint(scene, d, p, n, u, v, stretch) -> np.ndarray:
    """Texels (at texture scale 1) per pixel: the longer of the two ray differentials."""
    cam, f, r, up, pitch = _camera(scene)
    lengths = []
    for delta in (pitch * r, -pitch * up):
        d2 = d + delta
        t2 = np.einsum("ij,ij->i", n, p - cam) / np.einsum("ij,ij->i", n, d2)
        dp = cam + t2[:, None] * d2 - p
        lengths.append(np.hypot(np.einsum("ij,ij->i", u, dp) * stretch, np.einsum("ij,ij->i", v, dp)))
    return np.maximum(lengths[0], lengths[1])


def default_texture_scale(scene: Scene) -> float:
    """Texels per scene unit that make one texel about one pixel at the image's centre."""
    w, h = scene.resolution
    d = _rays(scene, np.array([w / 2]), np.array([h / 2]))
    hit, t = _intersect(scene, d)
    p, n, u, v, s, t, stretch = _surface(scene, d, t)
    if not hit[0]:
        raise RenderError(f"scene: the image's centre misses the {scene.shape}; aim the camera at it or give "
                          "texture_scale")
    return float(1.0 / _footprint(scene, d, p, n, u, v, stretch)[0])


@functools.lru_cache(maxsize=2)
def surface_samples(scene: Scene) -> SurfaceSamples:
    """Cast one ray per pixel and describe every pixel that sees the surface.

    The result depends on the scene alone (a frozen model), so it is kept for the last two
    scenes: rendering several BTFs in one scene, as the study does, casts the rays once.
    Its arrays are read-only.
    """
    w, h = scene.resolution
    scale = scene.texture_scale or default_texture_scale(scene)
    ys, xs = np.divmod(np.arange(w * h), w)
    d = _rays(scene, xs + 0.5, ys + 0.5)
    hit, t = _intersect(scene, d)
    pixels = np.nonzero(hit)[0]
    if pixels.size == 0:
        raise RenderError(f"scene: no pixel sees the {scene.shape}; the camera misses the sample")
    d = d[pixels]
    p, n, u, v, s, t, stretch = _surface(scene, d, t[pixels])
    psi = math.radians(scene.orientation_deg)
    xf = math.cos(psi) * u + math.sin(psi) * v
    yf = -math.sin(psi) * u + math.cos(psi) * v
    frame = np.stack([xf, yf, n], axis=1)  # (P, 3 axes, 3)

    def local(target) -> np.ndarray:
        w_ = np.asarray(target, float) - p
        w_ /= np.linalg.norm(w_, axis=1, keepdims=True)
        return np.einsum("pkj,pj->pk", frame, w_)

    cam = np.asarray(scene.camera, float)
    light = np.asarray(scene.light, float)
    view_l, light_l = local(cam), local(light)
    dist2 = np.einsum("ij,ij->i", light - p, light - p)
    d0 = np.sum((light - np.asarray(scene.look_at, float)) ** 2)
    irradiance = np.where(light_l[:, 2] > 0, scene.light_intensity * d0 / dist2, 0.0).astype(np.float32)
    su, tv = s * scale, t * scale
    col = math.cos(psi) * su + math.sin(psi) * tv
    row = -(-math.sin(psi) * su + math.cos(psi) * tv)
    lod = np.log2(np.maximum(_footprint(scene, d, p, n, u, v, stretch) * scale, 1e-9)).astype(np.float32)
    arrays = (pixels, light_l, view_l, col, row, lod, irradiance)
    for a in arrays:
        a.setflags(write=False)
    return SurfaceSamples((h, w), *arrays, scale)
