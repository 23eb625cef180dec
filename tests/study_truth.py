"""Small synthetic BTFs with a known material, for the study's tests.

A tileable fabric: a ribbed height field with a woven colour pattern, shaded per texel
by its own normal (Lambert plus an anisotropic sheen along the ribs), so the images
change with light and view the way a BTF does (the ribs' shading moves, the sheen
appears at grazing light). Built with `btfrig.render.btf.from_arrays` at the achieved
directions of a planned product, as a captured pre-scan would have them.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from btfrig.planning.planner import build_plan
from btfrig.rig import load_rig


def _unit(bonn_deg: np.ndarray) -> np.ndarray:
    t, p = np.radians(np.asarray(bonn_deg, float)).T
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=1)


@lru_cache(maxsize=4)
def planned_directions(product: str) -> tuple[np.ndarray, np.ndarray]:
    plan = build_plan(load_rig(None), product)
    angles = np.array([c.achieved.as_tuple() for c in plan.captures], float)
    return angles[:, :2], angles[:, 2:]


def fabric(size: int, seed: int = 3):
    """(albedo (size, size, 3), normals (size, size, 3)) of a tileable ribbed fabric."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] / size
    # Fine ribs every 4 texels (so a halved texture loses them, a quartered one averages
    # them away) and a weave every 16.
    ribs = np.sin(2 * np.pi * x * size / 4)
    weave = np.sign(np.sin(2 * np.pi * x * size / 16)) * np.sign(np.sin(2 * np.pi * y * size / 16))
    noise = rng.normal(0, 1, (size, size))
    noise = np.real(np.fft.ifft2(np.fft.fft2(noise) * np.exp(-((np.fft.fftfreq(size)[:, None] ** 2
                                                                + np.fft.fftfreq(size)[None, :] ** 2) * size ** 2 / 8))))
    noise /= np.abs(noise).max() + 1e-9
    base = np.array([0.55, 0.32, 0.18])
    albedo = base * (0.8 + 0.12 * weave[..., None] + 0.08 * noise[..., None])
    slope = 0.6 * np.cos(2 * np.pi * x * size / 4)  # d(height)/dx of the ribs
    normals = np.stack([-slope, 0.1 * noise, np.ones_like(slope)], axis=-1)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True)
    return albedo.astype(np.float32), normals.astype(np.float32)


def images_at(light_deg: np.ndarray, view_deg: np.ndarray, size: int) -> np.ndarray:
    """float32 (N, size, size, 3): the fabric's BTF images at the given direction pairs."""
    albedo, normals = fabric(size)
    out = np.empty((len(light_deg), size, size, 3), np.float32)
    for k, (l, v) in enumerate(zip(_unit(light_deg), _unit(view_deg))):
        lambert = np.clip(normals @ l, 0, None)
        h = l + v
        h /= np.linalg.norm(h)
        # sheen along the ribs (x): strongest when the half vector leans across them
        sheen = np.clip(normals @ h, 0, 1) ** 24 * (0.3 + 0.7 * abs(h[0]))
        out[k] = (albedo * lambert[..., None] + 0.25 * sheen[..., None]) / np.pi
    return out


def truth_btf(product: str = "azari22:azari22", size: int = 128):
    """The fabric as a pre-scan of `product` would hold it (planned achieved directions)."""
    from btfrig.render.btf import from_arrays

    light, view = planned_directions(product)
    return from_arrays(images_at(light, view, size), light, view)


def write_dataset(root, product: str = "azari22:azari22", size: int = 64, *, processed: bool = True):
    """A dataset folder holding the fabric's textures.zarr, written by processing's own
    store (`btfrig.processing.store`) at the planned achieved directions; with
    ``processed=False`` the last capture is left unprocessed."""
    from pathlib import Path

    from btfrig.processing.store import STORE_NAME, mark_processed, open_store, write_capture, write_metadata

    import shutil

    from btfrig.rig import DEFAULT_RIG_PATH

    root = Path(root)
    root.mkdir(parents=True)
    shutil.copyfile(DEFAULT_RIG_PATH, root / "rig.yaml")  # captured on the default rig
    light, view = planned_directions(product)
    images = images_at(light, view, size)
    store_path = root / STORE_NAME
    store = open_store(store_path, captures=len(light), size=size, tile_size=size, joints=["S1", "S2", "S3", "S4"],
                       attrs={"size": size, "tile_size": size})
    write_metadata(store, angles_deg=np.hstack([light, view]), light_dir=_unit(light), view_dir=_unit(view),
                   steps=np.zeros((len(light), 4), np.int64), exposure_s=np.full(len(light), 0.01))
    for k, image in enumerate(images):
        write_capture(store, store_path, k, image, image)
    done = np.arange(len(light) if processed else len(light) - 1)
    mark_processed(store, done)
    return root
