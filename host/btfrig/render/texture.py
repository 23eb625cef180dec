"""Texel lookup: bilinear, wrapping (the tiles tile), trilinear between mip levels where
the texture is minified.

A texture's mip levels (Williams, "Pyramidal parametrics", SIGGRAPH 1983) are 2 × 2 area
averages down to one texel. They are packed into one atlas per image, each level with
one extra column and row copied from its first (so bilinear filtering across the right
and bottom edges wraps to the left and top), so one `cv2.remap` call looks up any mix of
levels. The level is λ = log2 of the pixel's footprint in texels (the longer of its two
ray differentials, `geometry`); λ ≤ 0 is level 0, otherwise the two levels around λ are
blended linearly (OpenGL's LINEAR_MIPMAP_LINEAR).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

REMAP_MAX = 32000  # cv2.remap wants maps narrower than SHRT_MAX


@dataclass(frozen=True)
class AtlasLayout:
    """Where each mip level of an (H, W) texture sits in the atlas: (y, x, h, w) per level."""

    shape: tuple[int, int]
    levels: tuple[tuple[int, int, int, int], ...]
    atlas_shape: tuple[int, int]

    @classmethod
    def for_texture(cls, shape: tuple[int, int]) -> "AtlasLayout":
        h, w = shape
        sizes = [(h, w)]
        while max(sizes[-1]) > 1:
            sizes.append((max(1, sizes[-1][0] // 2), max(1, sizes[-1][1] // 2)))
        levels = [(0, 0, h, w)]
        x2 = w + 1
        for k, (hl, wl) in enumerate(sizes[1:], start=1):
            if k == 1:
                levels.append((0, w + 1, hl, wl))
            else:
                levels.append((sizes[1][0] + 1, x2, hl, wl))
                x2 += wl + 1
        height = max(y + hl + 1 for y, _, hl, _ in levels)
        width = max(x + wl + 1 for _, x, _, wl in levels)
        return cls((h, w), tuple(levels), (height, width))

    @property
    def top_level(self) -> int:
        return len(self.levels) - 1

    def coordinates(self, col: np.ndarray, row: np.ndarray, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Atlas x, y (float32, remap's pixel-centre convention) of level-0 texel positions at `level`."""
        level = np.asarray(level)
        lv = np.asarray(self.levels, np.float64)[level]  # (P, 4): y, x, h, w
        sx, sy = lv[:, 3] / self.shape[1], lv[:, 2] / self.shape[0]
        x = lv[:, 1] + np.mod(col * sx - 0.5, lv[:, 3])
        y = lv[:, 0] + np.mod(row * sy - 0.5, lv[:, 2])
        return x.astype(np.float32), y.astype(np.float32)


def mip_levels(image: np.ndarray) -> list[np.ndarray]:
    """The mip pyramid of an (H, W, C) image: 2 × 2 area averages down to 1 × 1.

    Examples
    --------
    >>> levels = mip_levels(np.arange(16, dtype=np.float32).reshape(4, 4, 1).repeat(3, axis=2))
    >>> [lv.shape[:2] for lv in levels], float(levels[-1][0, 0, 0])
    ([(4, 4), (2, 2), (1, 1)], 7.5)
    """
    out = [np.asarray(image, np.float32)]
    while max(out[-1].shape[:2]) > 1:
        h, w = out[-1].shape[:2]
        nh, nw = max(1, h // 2), max(1, w // 2)
        out.append(cv2.resize(out[-1], (nw, nh), interpolation=cv2.INTER_AREA).reshape(nh, nw, -1))
    return out


def build_atlas(image: np.ndarray, layout: AtlasLayout) -> np.ndarray:
    """Every mip level of `image` packed as `layout` says, each with its wrap column and row."""
    atlas = np.zeros((*layout.atlas_shape, 3), np.float32)
    for (y, x, h, w), level in zip(layout.levels, mip_levels(image)):
        atlas[y:y + h + 1, x:x + w + 1] = np.pad(level, ((0, 1), (0, 1), (0, 0)), mode="wrap")
    return atlas


def lookup(atlas: np.ndarray, x: np.ndarray, y: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Bilinear samples (n, 3) of the atlas at float32 positions x, y (n,)."""
    n = len(x)
    out = np.empty((n, 3), np.float32) if out is None else out
    for a in range(0, n, REMAP_MAX):
        b = min(n, a + REMAP_MAX)
        out[a:b] = cv2.remap(atlas, x[a:b].reshape(1, -1), y[a:b].reshape(1, -1), cv2.INTER_LINEAR,
                             borderMode=cv2.BORDER_REPLICATE).reshape(-1, 3)
    return out


def level_taps(lod: np.ndarray, top_level: int) -> tuple[np.ndarray, np.ndarray]:
    """(lower level (P,) int, weight of the level above (P,) float32) for trilinear filtering."""
    lam = np.clip(np.asarray(lod, np.float64), 0.0, float(top_level))
    lower = np.minimum(np.floor(lam).astype(np.int64), max(top_level - 1, 0))
    frac = (lam - lower).astype(np.float32) if top_level > 0 else np.zeros(len(lam), np.float32)
    return lower, frac
