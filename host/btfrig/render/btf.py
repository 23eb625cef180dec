"""A BTF as the renderer reads it: images with the achieved directions, read lazily.

Sources (`open_btf`):

* a dataset folder with ``textures.zarr`` (docs/processing.md, "The database"): the
  tileable ``tiles`` by default, or the full ``textures``; refused in one line while a
  capture is unprocessed;
* a ground-truth folder of the same layout (``btfrig sim truth ... --out DIR``);
* our UBO2003 zip export (docs/processing.md, "Exports"): 8-bit sRGB JPEGs of π·BTF,
  decoded back to linear BTF. The zip names only the requested angles in integer
  degrees, so those are the directions of a BTF read from it.

Subsets and downsampled views share the source and its cache of mip atlases
(`btfrig.render.texture`), so BTF-A taken from the pre-scan reads nothing twice.
"""

from __future__ import annotations

import re
import zipfile
from pathlib import Path

import cv2
import numpy as np

from .directions import unit_vectors
from .errors import RenderError

STORE_NAME = "textures.zarr"  # the processing's store name (docs/processing.md)
COMPONENTS = ("tiles", "textures")
UBO_NAME = re.compile(r"(\d{5}) tl(\d{3}) pl(\d{3}) tv(\d{3}) pv(\d{3})\.jpg$")


class _Source:
    """Where images come from: `read(k)` gives source image k as float32 (H, W, 3)."""

    def __init__(self, read, label: str) -> None:
        self.read = read
        self.label = label
        self.atlases: dict[tuple[int, int], np.ndarray] = {}  # (image, factor) -> mip atlas
        self.atlas_bytes = 0


class BTF:
    """Images of one surface, each with its achieved light and view direction.

    Attributes
    ----------
    light_dirs, view_dirs : (N, 2) float64
        Bonn angles (θ, φ) in degrees, one row per image.
    texture_shape : (int, int)
        (H, W) of every image.
    """

    def __init__(self, source: _Source, index, light_dirs, view_dirs, texture_shape, factor: int = 1) -> None:
        self._source = source
        self._index = np.asarray(index, np.int64)
        self.light_dirs = np.asarray(light_dirs, np.float64).reshape(-1, 2)
        self.view_dirs = np.asarray(view_dirs, np.float64).reshape(-1, 2)
        self.texture_shape = (int(texture_shape[0]), int(texture_shape[1]))
        self.factor = int(factor)
        if not (len(self._index) == len(self.light_dirs) == len(self.view_dirs)):
            raise RenderError(f"{source.label}: {len(self._index)} images but {len(self.light_dirs)} light and "
                              f"{len(self.view_dirs)} view directions")
        for name, d in (("light", self.light_dirs), ("view", self.view_dirs)):
            if not np.all(np.isfinite(d)) or np.any(d[:, 0] < 0) or np.any(d[:, 0] > 90):
                bad = int(np.nonzero(~(np.isfinite(d[:, 0]) & (d[:, 0] >= 0) & (d[:, 0] <= 90)) |
                                     ~np.isfinite(d[:, 1]))[0][0])
                raise RenderError(f"{source.label}: image {bad} has {name} direction {d[bad].tolist()}, "
                                  f"not a Bonn angle pair with θ in [0, 90]°")

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return f"BTF({self._source.label!r}, {len(self)} images, {self.texture_shape})"

    @property
    def label(self) -> str:
        return self._source.label

    @property
    def light_unit(self) -> np.ndarray:
        return unit_vectors(self.light_dirs)

    @property
    def view_unit(self) -> np.ndarray:
        return unit_vectors(self.view_dirs)

    def image(self, i: int) -> np.ndarray:
        """Image `i` as float32 (H, W, 3) linear BTF (1/sr), read now."""
        img = np.asarray(self._source.read(int(self._index[i])), np.float32)
        if self.factor > 1:
            f = self.factor
            h, w = self.texture_shape
            img = img[: h * f, : w * f].reshape(h, f, w, f, 3).mean(axis=(1, 3), dtype=np.float32)
        return img

    def subset(self, indices) -> "BTF":
        """The same images, only those at `indices` (nothing is read or copied)."""
        idx = np.asarray(indices, np.int64).ravel()
        if idx.size and (idx.min() < -len(self) or idx.max() >= len(self)):
            raise RenderError(f"{self.label}: subset index out of range for {len(self)} images")
        return BTF(self._source, self._index[idx], self.light_dirs[idx], self.view_dirs[idx],
                   self.texture_shape, self.factor)

    def downsampled(self, factor: int) -> "BTF":
        """The same images at 1/`factor` of the resolution (area average; 2 halves it)."""
        factor = int(factor)
        h, w = self.texture_shape
        if factor < 1 or h % factor or w % factor:
            raise RenderError(f"{self.label}: cannot downsample {h} x {w} textures by {factor}")
        return BTF(self._source, self._index, self.light_dirs, self.view_dirs,
                   (h // factor, w // factor), self.factor * factor)

    def pairs(self) -> list[tuple[tuple[float, float], tuple[float, float]]]:
        """((θi, φi), (θo, φo)) per image, for reports."""
        return [((float(a), float(b)), (float(c), float(d)))
                for (a, b), (c, d) in zip(self.light_dirs, self.view_dirs)]

    # The renderer's cache of mip atlases lives with the source (shared by subsets).
    def _atlas_key(self, i: int) -> tuple[int, int]:
        return int(self._index[i]), self.factor


def from_arrays(images, light_dirs, view_dirs, *, label: str = "arrays") -> BTF:
    """An in-memory BTF: `images` (N, H, W, 3) linear, directions (N, 2) Bonn degrees.

    Examples
    --------
    >>> btf = from_arrays(np.ones((2, 4, 4, 3)), [[0, 0], [45, 90]], [[0, 0], [0, 0]])
    >>> len(btf), btf.texture_shape, btf.image(1).dtype.name
    (2, (4, 4), 'float32')
    """
    stack = np.asarray(images, np.float32)
    if stack.ndim != 4 or stack.shape[3] != 3 or len(stack) == 0:
        raise RenderError(f"{label}: images must be (N, H, W, 3) with N > 0, got shape {stack.shape}")
    return BTF(_Source(lambda k: stack[k], label), np.arange(len(stack)), light_dirs, view_dirs, stack.shape[1:3])


def open_btf(path: str | Path, *, component: str = "tiles") -> BTF:
    """Open a dataset (textures.zarr), a ground-truth folder or a UBO2003 zip as a BTF."""
    p = Path(path)
    if p.is_file():
        if zipfile.is_zipfile(p):
            return _open_ubo2003(p)
        raise RenderError(f"{p}: neither a dataset folder, a textures.zarr nor a UBO2003 zip")
    store = p if p.name.endswith(".zarr") else p / STORE_NAME
    if not store.is_dir():
        raise RenderError(f"{p}: no {STORE_NAME}; process the dataset first (`btfrig process {p}`)")
    return _open_zarr(store, component)


def _open_zarr(store: Path, component: str) -> BTF:
    import zarr

    if component not in COMPONENTS:
        raise RenderError(f"{store}: component must be one of {', '.join(COMPONENTS)}, got {component!r}")
    try:
        root = zarr.open_group(str(store), mode="r")
        images, angles, processed = root[component], np.asarray(root["angles_deg"][:], float), np.asarray(root["processed"][:])
    except (KeyError, FileNotFoundError, ValueError) as exc:
        raise RenderError(f"{store}: not a texture store ({exc})") from None
    missing = np.nonzero(processed == 0)[0]
    if missing.size:
        raise RenderError(f"{store}: {missing.size} of {len(processed)} captures are unprocessed (first: capture "
                          f"{int(missing[0])}); run `btfrig process` on the dataset first")
    if images.ndim != 4 or images.shape[3] != 3 or angles.shape != (images.shape[0], 4):
        raise RenderError(f"{store}: {component} has shape {images.shape}, angles {angles.shape}; "
                          "expected [capture, y, x, 3] and [capture, 4]")
    return BTF(_Source(lambda k: images[k], str(store)), np.arange(images.shape[0]), angles[:, :2], angles[:, 2:],
               images.shape[1:3])


def _open_ubo2003(path: Path) -> BTF:
    zf = zipfile.ZipFile(path)
    names, angles = [], []
    for name in zf.namelist():
        m = UBO_NAME.search(name)
        if m:
            names.append(name)
            angles.append([float(g) for g in m.groups()[1:]])
    if not names:
        raise RenderError(f"{path}: no UBO2003 image names (`NNNNN tlTTT plPPP tvTTT pvPPP.jpg`) in the zip")
    first = _decode_jpeg(zf, names[0], path)

    def read(k: int) -> np.ndarray:
        return _decode_jpeg(zf, names[k], path)

    a = np.array(angles)
    return BTF(_Source(read, str(path)), np.arange(len(names)), a[:, :2], a[:, 2:], first.shape[:2])


def _decode_jpeg(zf: zipfile.ZipFile, name: str, path: Path) -> np.ndarray:
    """A UBO2003 JPEG back to linear BTF: sRGB-decoded reflectance factor / π."""
    bgr = cv2.imdecode(np.frombuffer(zf.read(name), np.uint8), cv2.IMREAD_COLOR)
    if bgr is None:
        raise RenderError(f"{path}: {name} is not a readable JPEG")
    v = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / np.float32(255)
    linear = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    return (linear / np.pi).astype(np.float32)
