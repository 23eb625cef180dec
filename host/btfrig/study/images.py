"""The report's pictures: PNG bytes of renders, VDP probability maps and their colour scale."""

from __future__ import annotations

import base64
from functools import lru_cache

import cv2
import numpy as np

# Probability maps are drawn with matplotlib's "turbo" scale (0 dark blue, 1 dark red),
# as the thesis's figure 5.9 draws them with a rainbow scale.
COLOUR_MAP = "turbo"


def png(rgb: np.ndarray) -> bytes:
    """PNG bytes of a uint8 (H, W, 3) RGB or (H, W) grey image."""
    image = np.asarray(rgb)
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    ok, data = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:  # pragma: no cover - OpenCV refuses only shapes we never make
        raise ValueError(f"cannot encode an image of shape {image.shape} as PNG")
    return data.tobytes()


@lru_cache(maxsize=1)
def _lookup_table() -> np.ndarray:
    from matplotlib import colormaps

    return np.round(colormaps[COLOUR_MAP](np.linspace(0.0, 1.0, 256))[:, :3] * 255).astype(np.uint8)


def probability_colours(probability: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """uint8 (H, W, 3): the probability map in the colour scale; off the surface grey."""
    codes = np.clip(np.round(np.nan_to_num(probability) * 255), 0, 255).astype(np.uint8)
    out = _lookup_table()[codes]
    if mask is not None:
        out[~mask] = 48
    return out


def colour_scale(width: int = 256, height: int = 18) -> np.ndarray:
    """uint8 (height, width, 3): the scale from P = 0 (left) to P = 1 (right)."""
    ramp = np.linspace(0.0, 1.0, width)[None, :].repeat(height, axis=0)
    return probability_colours(ramp)


def data_uri(png_bytes: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(png_bytes).decode("ascii")


def thumbnail(rgb: np.ndarray, width: int = 640) -> np.ndarray:
    """A smaller copy (area average) for the HTML page; the full-size PNGs sit beside it."""
    h, w = rgb.shape[:2]
    if w <= width:
        return rgb
    return cv2.resize(rgb, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
