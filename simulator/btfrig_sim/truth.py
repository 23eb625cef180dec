"""The synthetic fabric's ground truth as a BTF dataset (`btfrig sim truth`).

A folder of the processed-dataset layout (docs/processing.md, "The database"), rendered
straight from the material model (`camera/fabric.py`): no camera, noise, flat field or
registration, and the achieved directions are the requested ones, exactly.

    OUT/
      truth.yaml      format btfrig-truth/1: the product, sizes, texel pitch, fabric parameters
      textures.zarr/  tiles [capture, size, size, 3] float16, angles_deg, light_dir, view_dir,
                      steps (zeros), exposure_s (zeros), processed (ones);
                      textures [capture, N, N, 3] (the whole sample) only with texture_size

The tiles are the region processing crops (the central 550/1024 of the sample, taken an
eighth larger) sampled at texel centres, with the processing's linear edge blending over
the first eighth of the rows and columns, so the truth tiles the way processed tiles do.
`truth_points` gives the same function at any continuous texel position and any
directions: the exact value a renderer's per-pixel lookup approximates.

The folder is written under a temporary name beside OUT and renamed when complete.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
from pathlib import Path
from typing import Callable

import numpy as np

from btfrig.atomic_file import write_atomic
from btfrig.config_yaml import dump_json_yaml
from btfrig.errors import BtfrigError

from .camera.fabric import Corduroy, CorduroyParams

CROP = 550 / 1024  # the central part of the sample processing turns into a tile
BLEND = 0.125  # the blended band, as a fraction of the tile


@dataclasses.dataclass(frozen=True)
class TileGeometry:
    """Where a `size`² tile sits on the sample (mm) and its blended band (texels)."""

    size: int
    sample_mm: float

    @property
    def band(self) -> int:
        return max(1, int(round(BLEND * self.size)))

    @property
    def pitch_mm(self) -> float:
        return self.sample_mm * CROP / self.size

    def grid_mm(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sample-frame mm of continuous positions (texel centre k at k) on the tile's unblended grid."""
        side = (self.size + self.band) * self.pitch_mm
        return -side / 2 + (x + 0.5) * self.pitch_mm, side / 2 - (y + 0.5) * self.pitch_mm

    def terms(self, c: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
        """(grid position, weight) pairs whose blend is the tile at texel-centre position c (wrapped)."""
        g = np.mod(c, self.size)
        b = self.band
        in_band = g < b
        return [(np.where(in_band, g + self.size, g), np.where(in_band, 1 - g / b, 1.0)),
                (g, np.where(in_band, g / b, 0.0))]


def truth_points(fabric: Corduroy, geometry: TileGeometry, col, row, wi, wo) -> np.ndarray:
    """The truth tile (N, 3) at continuous texel positions (texel k spans [k, k + 1)), directions (N, 3)."""
    col, row = np.asarray(col, float).ravel() - 0.5, np.asarray(row, float).ravel() - 0.5
    out = np.zeros((len(col), 3))
    for gx, wx in geometry.terms(col):
        for gy, wy in geometry.terms(row):
            w = wx * wy
            use = np.nonzero(w > 0)[0]
            if use.size:
                x, y = geometry.grid_mm(gx[use], gy[use])
                out[use] += w[use, None] * fabric.btf_points(x, y, np.asarray(wi)[use] if np.ndim(wi) == 2 else wi,
                                                             np.asarray(wo)[use] if np.ndim(wo) == 2 else wo)
    return out


def truth_tile(fabric: Corduroy, geometry: TileGeometry, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """The (size, size, 3) truth tile for one pair of unit directions."""
    n, b = geometry.size, geometry.band
    side = n + b
    k = np.arange(side, dtype=float)
    xx, yy = np.meshgrid(k, k)
    x, y = geometry.grid_mm(xx.ravel(), yy.ravel())
    big = fabric.btf_points(x, y, wi, wo).reshape(side, side, 3)
    w = (np.arange(b) / b)[:, None]
    cols = big[:, :n].copy()
    cols[:, :b] = (1 - w.T[..., None]) * big[:, n:n + b] + w.T[..., None] * big[:, :b]
    tile = cols[:n].copy()
    tile[:b] = (1 - w[..., None]) * cols[n:n + b] + w[..., None] * cols[:b]
    return tile


def _unit(angles: np.ndarray) -> np.ndarray:
    t, p = np.radians(angles[:, 0]), np.radians(angles[:, 1])
    return np.stack([np.sin(t) * np.cos(p), np.sin(t) * np.sin(p), np.cos(t)], axis=1)


def write_truth(out: str | Path, pairs: np.ndarray, *, size: int = 256, texture_size: int = 0, product: str = "",
                params: CorduroyParams | None = None, progress: Callable[[int, int], None] | None = None) -> Path:
    """Write the truth for `pairs` (N, 4) of (θi, φi, θo, φo) degrees into a new folder `out`."""
    import zarr

    out = Path(out)
    if out.exists():
        raise BtfrigError(f"{out}: exists; the truth is written into a new folder")
    if not (8 <= size <= 4096) or not (texture_size == 0 or 8 <= texture_size <= 4096):
        raise BtfrigError(f"truth: size must be in [8, 4096] (and texture size 0 or in it), got {size}, {texture_size}")
    pairs = np.asarray(pairs, float).reshape(-1, 4)
    fabric = Corduroy.shared(params or CorduroyParams())
    geometry = TileGeometry(size, float(fabric.params.size_mm[0]))
    tmp = out.with_name(f".{out.name}.partial-{os.getpid()}")
    shutil.rmtree(tmp, ignore_errors=True)
    try:
        tmp.mkdir(parents=True)
        n = len(pairs)
        root = zarr.open_group(str(tmp / "textures.zarr"), mode="w")
        tiles = root.create_array("tiles", shape=(n, size, size, 3), chunks=(1, size, size, 3), dtype="float16")
        if texture_size:
            textures = root.create_array("textures", shape=(n, texture_size, texture_size, 3),
                                         chunks=(1, texture_size, texture_size, 3), dtype="float16")
        wi, wo = _unit(pairs[:, :2]), _unit(pairs[:, 2:])
        for k in range(n):
            tiles[k] = truth_tile(fabric, geometry, wi[k], wo[k]).astype(np.float16)
            if texture_size:
                textures[k] = fabric.btf(*pairs[k], texel_mm=fabric.params.size_mm[0] / texture_size).astype(np.float16)
            if progress:
                progress(k + 1, n)
        root.create_array("angles_deg", data=pairs, chunks=(n, 4))
        root.create_array("light_dir", data=wi, chunks=(n, 3))
        root.create_array("view_dir", data=wo, chunks=(n, 3))
        root.create_array("steps", data=np.zeros((n, 0), np.int64), chunks=(n, 1))
        root.create_array("exposure_s", data=np.zeros(n), chunks=(n,))
        root.create_array("processed", data=np.ones(n, np.uint8), chunks=(n,))
        meta = {"format": "btfrig-truth/1", "product": product, "captures": n, "size": size,
                "texture_size": texture_size, "tile_pitch_mm": geometry.pitch_mm, "crop": CROP, "blend": BLEND,
                "fabric": {k: list(v) if isinstance(v, tuple) else v for k, v in dataclasses.asdict(fabric.params).items()}}
        root.attrs.update({"truth": meta, "size": texture_size or size, "tile_size": size,
                           "units": "BTF 1/sr, linear sRGB", "conventions": "Bonn angles; row 0 is the sample's +y edge"})
        write_atomic(tmp / "truth.yaml", dump_json_yaml(meta).encode())
        os.replace(tmp, out)
        fd = os.open(out.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out
