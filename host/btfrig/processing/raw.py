"""Reading camera RAW files into linear sensor data (the edge of the pipeline: file I/O).

Two ways in, both through rawpy (LibRaw):

* `read_mosaic` gives the Bayer mosaic itself, black level removed, in DN, with the
  colour of every photosite. Dark-frame subtraction has to happen here, before any
  interpolation mixes a hot photosite into its neighbours.
* `decode_linear` is rawpy's own development, held linear: no gamma curve, no
  automatic brightening, a fixed (unit) white balance, camera-native colour, and the
  file's own black and white levels. It is what calibration previews use and the
  reference the fast path is checked against.

`demosaic` interpolates a (dark-cleaned) mosaic bilinearly with OpenCV: the same
linear model as LibRaw's LINEAR demosaic, applied only to the rows and columns the
caller needs, which is what lets one 24 MP frame go through the whole pipeline in
about the time rawpy needs to develop it once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .errors import NotARawError

# LibRaw's colour indices in raw_pattern: 0 R, 1 G, 2 B, 3 the second G.
_CHANNEL_OF_INDEX = {0: 0, 1: 1, 2: 2, 3: 1}
# OpenCV names a Bayer pattern by the 2×2 block starting at its second row and column
# (its own documented convention), so an RGGB sensor is COLOR_BayerBG2RGB.
_CV_BAYER = {
    ((0, 1), (1, 2)): cv2.COLOR_BayerBG2RGB,
    ((2, 1), (1, 0)): cv2.COLOR_BayerRG2RGB,
    ((1, 0), (2, 1)): cv2.COLOR_BayerGR2RGB,
    ((1, 2), (0, 1)): cv2.COLOR_BayerGB2RGB,
}
# The demosaic works in uint16; a pedestal keeps noise below zero (after dark
# subtraction) representable, and is removed again afterwards (the interpolation is linear).
_PEDESTAL_DN = 1024.0


@dataclass(frozen=True)
class Mosaic:
    """A RAW frame's Bayer data, black level subtracted.

    Attributes
    ----------
    data : (H, W) float32
        Signal in DN above black (may be negative: read noise).
    pattern : (2, 2) int
        Colour channel (0 R, 1 G, 2 B) of the photosites of each 2×2 block.
    white_dn : float
        The file's white level minus its black level: the largest signal.
    path : str
        Where it came from, for error messages.
    """

    data: np.ndarray
    pattern: np.ndarray
    white_dn: float
    path: str = ""

    def channel_mask(self, channel: int) -> np.ndarray:
        """Boolean (H, W): photosites of `channel` (0 R, 1 G, 2 B)."""
        h, w = self.data.shape
        tile = self.pattern == channel
        return np.tile(tile, (h // 2 + 1, w // 2 + 1))[:h, :w]


def _open(path: str | Path):
    import rawpy

    if not Path(path).is_file():
        raise NotARawError(f"{path}: no such file")
    try:
        return rawpy.imread(str(path))
    except FileNotFoundError:
        raise NotARawError(f"{path}: no such file") from None
    except (rawpy.LibRawError, OSError) as exc:  # LibRawFileUnsupportedError, IOError, ...
        raise NotARawError(f"{path}: not a camera RAW file rawpy can read ({type(exc).__name__}: {exc})") from None


def read_mosaic(path: str | Path) -> Mosaic:
    """Read the Bayer mosaic of a RAW file, minus the file's per-channel black levels.

    Parameters
    ----------
    path : path-like
        A RAW file (DNG, NEF, ...).

    Returns
    -------
    Mosaic

    Raises
    ------
    NotARawError
        The file is missing, or is not a RAW file LibRaw can read.

    Examples
    --------
    >>> m = read_mosaic("raw/capture-00000.dng")  # doctest: +SKIP
    >>> m.data.shape, m.white_dn                  # doctest: +SKIP
    ((1004, 1504), 14920.0)
    """
    with _open(path) as raw:
        visible = raw.raw_image_visible
        pattern_idx = np.asarray(raw.raw_pattern)
        if pattern_idx.shape != (2, 2):
            raise NotARawError(f"{path}: not a 2×2 Bayer sensor (raw_pattern {pattern_idx.tolist()})")
        black = np.asarray(raw.black_level_per_channel, np.float32)
        white = float(raw.white_level)
        data = visible.astype(np.float32)
        if np.all(black == black[0]):
            data -= black[0]  # one level for all channels (the usual case): no per-photosite lookup
        else:
            data -= black[np.asarray(raw.raw_colors_visible)]
        pattern = np.vectorize(_CHANNEL_OF_INDEX.get)(pattern_idx).astype(int)
        return Mosaic(data, pattern, white - float(black.max()), str(path))


def decode_linear(path: str | Path, *, half_size: bool = False) -> np.ndarray:
    """rawpy's development of a RAW file, kept linear: (H, W, 3) float32 camera RGB, 0..1.

    No gamma, no auto-brightening, unit white balance, camera-native colour
    (`rawpy.ColorSpace.raw`), LibRaw's LINEAR demosaic, the file's black and white
    levels; 1.0 is the white level.

    Parameters
    ----------
    path : path-like
    half_size : bool, keyword-only
        Take each 2×2 block as one pixel (no interpolation): fast previews.

    Raises
    ------
    NotARawError
    """
    import rawpy

    with _open(path) as raw:
        rgb = raw.postprocess(
            gamma=(1, 1),
            no_auto_bright=True,
            output_bps=16,
            user_flip=0,
            output_color=rawpy.ColorSpace.raw,
            user_wb=[1.0, 1.0, 1.0, 1.0],
            demosaic_algorithm=rawpy.DemosaicAlgorithm.LINEAR,
            half_size=half_size,
        )
    return rgb.astype(np.float32) / 65535.0


def demosaic(mosaic: np.ndarray, pattern: np.ndarray, *, rows: slice | None = None, cols: slice | None = None) -> np.ndarray:
    """Bilinear demosaic of a (window of a) mosaic in DN: (h, w, 3) float32, camera RGB.

    Parameters
    ----------
    mosaic : (H, W) float array
        Signal in DN above black, as in `Mosaic.data` (dark-cleaned or not).
    pattern : (2, 2) int
        Channel of each photosite of a 2×2 block (`Mosaic.pattern`).
    rows, cols : slice, keyword-only
        The window to interpolate (default: everything). Windows are widened to even
        offsets internally so the Bayer phase is kept, and by a margin so the edge
        pixels are interpolated from real neighbours.

    Returns
    -------
    (h, w, 3) float32
        Values in DN, same scale as the mosaic.
    """
    h, w = mosaic.shape
    rows = rows or slice(0, h)
    cols = cols or slice(0, w)
    r0, r1 = max((rows.start or 0) - 2, 0) // 2 * 2, min((rows.stop if rows.stop is not None else h) + 2, h)
    c0, c1 = max((cols.start or 0) - 2, 0) // 2 * 2, min((cols.stop if cols.stop is not None else w) + 2, w)
    key = tuple(tuple(int(v) for v in row) for row in np.asarray(pattern))
    if key not in _CV_BAYER:
        raise NotARawError(f"unsupported Bayer pattern {key}")
    # One float temporary, worked in place (a 24 MP frame's window is tens of MB a copy).
    tmp = mosaic[r0:r1, c0:c1] + np.float32(_PEDESTAL_DN)
    np.clip(tmp, 0, 65535, out=tmp)
    np.rint(tmp, out=tmp)
    u16 = tmp.astype(np.uint16)
    del tmp
    rgb16 = cv2.cvtColor(u16, _CV_BAYER[key])
    del u16
    rgb = rgb16.astype(np.float32)
    del rgb16
    rgb -= _PEDESTAL_DN
    y0, x0 = (rows.start or 0) - r0, (cols.start or 0) - c0
    y1 = y0 + ((rows.stop if rows.stop is not None else h) - (rows.start or 0))
    x1 = x0 + ((cols.stop if cols.stop is not None else w) - (cols.start or 0))
    return rgb[y0:y1, x0:x1]


def read_exposure_s(path: str | Path) -> float | None:
    """The ExposureTime tag of a TIFF-based RAW (DNG, NEF), in seconds; None if absent."""
    import tifffile

    try:
        with tifffile.TiffFile(str(path)) as tif:
            for page in tif.pages[:1]:
                tag = page.tags.get("ExposureTime")
                if tag is None:
                    exif = page.tags.get("ExifTag")
                    value = (exif.value or {}).get("ExposureTime") if exif is not None else None
                else:
                    value = tag.value
                if value is None:
                    return None
                if isinstance(value, tuple):
                    return float(value[0]) / float(value[1])
                return float(value)
    except (tifffile.TiffFileError, OSError, ValueError) as exc:
        raise NotARawError(f"{path}: cannot read its tags ({exc})") from None
    return None
