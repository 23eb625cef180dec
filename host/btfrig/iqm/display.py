"""Viewing conditions: how image values become luminance on the retina's scale.

The perceptual metrics (`vdp`, `vdm`, `vabiqm`) need two facts the pixels do not carry:
the luminance each pixel value produces on the screen, and how many pixels fall into one
degree of visual angle. `Display` holds both. Its defaults are the thesis's viewing
conditions (Azari 2018, sections 4 and 6): a 24-inch 1920x1080 monitor seen from 0.7 m,
about 44 pixels per degree.

The transfer curve is the sRGB one (IEC 61966-2-1): display values are decoded to linear
light, mixed to relative luminance with the Rec. 709 weights, and mapped between the
black level and the peak luminance (a simple gain-offset display model, as in
Mantiuk et al. 2011, HDR-VDP-2, section 2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from btfrig.iqm._validate import as_image, data_range_for

# Rec. 709 / sRGB primaries: relative luminance weights of linear R, G, B.
REC709_LUMA = (0.2126, 0.7152, 0.0722)


@dataclass(frozen=True)
class Display:
    """A display and the observer's distance from it.

    Parameters
    ----------
    diagonal_inches : float, default 24.0
        Screen diagonal in inches.
    resolution : (int, int), default (1920, 1080)
        Screen size in pixels, (width, height). Square pixels are assumed.
    distance_m : float, default 0.7
        Viewing distance from the eye to the screen in metres.
    peak_luminance : float, default 100.0
        Luminance of full white in cd/m^2 (a typical office LCD setting).
    black_level : float, default 0.5
        Luminance of full black in cd/m^2 (screen black plus reflected ambient light).
    """

    diagonal_inches: float = 24.0
    resolution: tuple[int, int] = (1920, 1080)
    distance_m: float = 0.7
    peak_luminance: float = 100.0
    black_level: float = 0.5

    def __post_init__(self) -> None:
        for key in ("diagonal_inches", "distance_m", "peak_luminance"):
            value = getattr(self, key)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"Display.{key} must be a positive finite number, got {value!r}")
        if not (math.isfinite(self.black_level) and 0 <= self.black_level < self.peak_luminance):
            raise ValueError(
                f"Display.black_level must be in [0, peak_luminance={self.peak_luminance}), got {self.black_level!r}"
            )
        if len(self.resolution) != 2 or min(self.resolution) < 1:
            raise ValueError(f"Display.resolution must be (width, height) in pixels, got {self.resolution!r}")

    @property
    def pixel_pitch_m(self) -> float:
        """Size of one (square) pixel in metres."""
        width, height = self.resolution
        return self.diagonal_inches * 0.0254 / math.hypot(width, height)

    def pixels_per_degree(self) -> float:
        """Pixels per degree of visual angle at the screen centre.

        One degree spans ``2 d tan(0.5 deg)`` metres on the screen at distance ``d``.
        """
        span = 2.0 * self.distance_m * math.tan(math.radians(0.5))
        return span / self.pixel_pitch_m

    def luminance(self, image, *, data_range: float | None = None, linear: bool = False) -> np.ndarray:
        """Luminance in cd/m^2 that the display emits for `image`.

        Parameters
        ----------
        image : array (H, W) or (H, W, 3)
            Display values. Grey images are taken as R = G = B.
        data_range : float, optional
            Value of full white; implied by integer dtypes, required for floats.
        linear : bool, default False
            True when the values are already linear light (skip the sRGB decoding).

        Returns
        -------
        float32 array (H, W)
        """
        array = as_image(image, name="image")
        scale = data_range_for(array, data_range)
        if array.ndim == 3:
            if array.shape[2] == 4:
                array = array[:, :, :3]  # drop alpha
            elif array.shape[2] not in (1, 3):
                raise ValueError(f"image has {array.shape[2]} channels; expected 1, 3 (RGB) or 4 (RGBA)")
            if array.shape[2] == 1:
                array = array[:, :, 0]
        if array.dtype in (np.uint8, np.uint16) and scale == np.iinfo(array.dtype).max:
            relative = self._relative_from_table(array, linear)
        else:
            values = np.clip(array.astype(np.float32) / np.float32(scale), 0.0, 1.0)
            if not linear:
                values = srgb_to_linear(values)
            relative = _mix_luma(values)
        span = np.float32(self.peak_luminance - self.black_level)
        relative *= span
        relative += np.float32(self.black_level)
        return relative

    @staticmethod
    def _relative_from_table(array: np.ndarray, linear: bool) -> np.ndarray:
        """Relative luminance of 8/16-bit values through a lookup table (exact, fast)."""
        top = np.iinfo(array.dtype).max
        codes = np.arange(top + 1, dtype=np.float32) / np.float32(top)
        table = codes if linear else srgb_to_linear(codes).astype(np.float32)
        if array.ndim == 2:
            return table[array]
        weights = np.float32(REC709_LUMA)
        if array.dtype == np.uint8:  # cv2.LUT: one pass per channel, and it is fast
            lut = np.dstack([table * w for w in weights]).reshape(1, 256, 3).astype(np.float32)
            return _mix_luma(cv2.LUT(array, lut), weights=(1.0, 1.0, 1.0))
        return _mix_luma(table[array])

    def values_for_luminance(self, luminance) -> np.ndarray:
        """Grey display values in [0, 1] (sRGB-encoded) that produce `luminance` cd/m^2.

        The inverse of `luminance` for grey images; used to build test stimuli with a
        known luminance contrast.
        """
        lum = np.asarray(luminance, dtype=np.float64)
        relative = (lum - self.black_level) / (self.peak_luminance - self.black_level)
        if np.any(relative < 0) or np.any(relative > 1):
            raise ValueError(
                f"luminance outside the display's range [{self.black_level}, {self.peak_luminance}] cd/m^2"
            )
        return linear_to_srgb(relative)


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """Decode sRGB values in [0, 1] to linear light (IEC 61966-2-1); float32 result."""
    values = np.asarray(values, dtype=np.float32)
    high = cv2.pow((values + np.float32(0.055)) * np.float32(1 / 1.055), 2.4)
    low = values * np.float32(1 / 12.92)
    return np.where(values <= np.float32(0.04045), low, high)


def _mix_luma(values: np.ndarray, weights=REC709_LUMA) -> np.ndarray:
    """Relative luminance of linear RGB (H, W, 3) as weighted sum; grey passes through."""
    if values.ndim == 2:
        return values.astype(np.float32, copy=True)
    matrix = np.float32([weights])
    return cv2.transform(values.astype(np.float32, copy=False), matrix)


def linear_to_srgb(values: np.ndarray) -> np.ndarray:
    """Encode linear light in [0, 1] as sRGB values (IEC 61966-2-1)."""
    values = np.asarray(values)
    low = values * 12.92
    high = 1.055 * np.power(np.maximum(values, 0.0031308), 1.0 / 2.4) - 0.055
    return np.where(values <= 0.0031308, low, high)


@dataclass(frozen=True)
class ViewingConditions:
    """How the images are seen: the display, its geometry and how values are coded.

    One object for the visual models (`vdp`, `vdm`, `vabiqm`) instead of the same four
    keywords on each.

    Parameters
    ----------
    display : Display, default Display()
        Screen luminance and geometry (24-inch 1920x1080 at 0.7 m, 100 cd/m^2 peak,
        0.5 cd/m^2 black).
    ppd : float, optional
        Pixels per degree; overrides the display's geometry (the display still maps
        values to luminance).
    data_range : float, optional
        Value of full white; implied by integer dtypes, required for floats.
    linear : bool, default False
        Values are linear light rather than sRGB-encoded.

    Examples
    --------
    >>> viewing = ViewingConditions(display=Display(black_level=1.0), ppd=44.81, data_range=1.0)
    >>> round(viewing.pixels_per_degree, 2)
    44.81
    >>> [round(float(v), 1) for v in viewing.luminance(np.array([[0.0, 1.0]]))[0]]
    [1.0, 100.0]
    >>> round(ViewingConditions().pixels_per_degree, 1)  # the display's own geometry
    44.2
    """

    display: Display = field(default_factory=Display)
    ppd: float | None = None
    data_range: float | None = None
    linear: bool = False

    def __post_init__(self) -> None:
        resolve_ppd(self.display, self.ppd)  # raises for a wrong display or ppd
        if self.data_range is not None and not (isinstance(self.data_range, (int, float))
                                                and math.isfinite(self.data_range) and self.data_range > 0):
            raise ValueError(f"ViewingConditions.data_range must be a positive finite number, got {self.data_range!r}")
        if not isinstance(self.linear, bool):
            raise ValueError(f"ViewingConditions.linear must be True or False, got {self.linear!r}")

    @property
    def pixels_per_degree(self) -> float:
        """The explicit `ppd`, or the display's at its viewing distance."""
        return resolve_ppd(self.display, self.ppd)[1]

    def luminance(self, image) -> np.ndarray:
        """Luminance in cd/m^2 of `image` on this display (float32 (H, W))."""
        return self.display.luminance(image, data_range=self.data_range, linear=self.linear)


def viewing_or_default(viewing: ViewingConditions | None) -> ViewingConditions:
    """`viewing`, or the default conditions; anything else is refused with a clear error."""
    if viewing is None:
        return ViewingConditions()
    if not isinstance(viewing, ViewingConditions):
        raise ValueError(f"viewing must be a btfrig.iqm.display.ViewingConditions, got {type(viewing).__name__}")
    return viewing


def resolve_ppd(display: Display | None, ppd: float | None) -> tuple[Display, float]:
    """The display to use and its pixels per degree; an explicit `ppd` wins."""
    display = Display() if display is None else display
    if not isinstance(display, Display):
        raise ValueError(f"display must be a btfrig.iqm.display.Display, got {type(display).__name__}")
    if ppd is None:
        return display, display.pixels_per_degree()
    if not (isinstance(ppd, (int, float)) and math.isfinite(ppd) and ppd > 0):
        raise ValueError(f"ppd must be a positive finite number of pixels per degree, got {ppd!r}")
    return display, float(ppd)
