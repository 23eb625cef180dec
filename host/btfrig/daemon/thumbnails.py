"""A small JPEG of a RAW frame for the page (rawpy's own demosaic at half size)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
import rawpy


@lru_cache(maxsize=64)
def _thumbnail(path: str, mtime_ns: int, width: int) -> bytes:
    with rawpy.imread(path) as raw:
        rgb = raw.postprocess(half_size=True, use_camera_wb=True, output_bps=8, no_auto_bright=False)
    h, w = rgb.shape[:2]
    small = cv2.resize(rgb, (width, max(1, round(h * width / w))), interpolation=cv2.INTER_AREA)
    ok, jpeg = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(small), cv2.COLOR_RGB2BGR),
                            [cv2.IMWRITE_JPEG_QUALITY, 85])
    if not ok:
        raise ValueError(f"{path}: cannot encode a thumbnail")
    return jpeg.tobytes()


def thumbnail_jpeg(path: Path, *, width: int = 320) -> bytes:
    """A `width`-pixel-wide JPEG of the RAW at `path` (cached per file and modification time)."""
    try:
        return _thumbnail(str(path), path.stat().st_mtime_ns, width)
    except (rawpy.LibRawError, OSError) as exc:
        raise ValueError(f"{path.name}: not a RAW frame rawpy can read ({exc})") from None
