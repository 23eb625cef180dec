"""Flat targets the camera can photograph, as albedo textures in their own frame.

A target's frame: origin at its centre, x to the right, y up, z out of its face (towards
the viewer). A texture's row 0 is the target's +y edge and column 0 its −x edge, at
`texel_mm` per texel. Albedos are linear-sRGB reflectances of a matte (Lambertian)
surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .colour import lab_d50_to_linear_srgb
from .texture import bilinear

HOLDER_ALBEDO = 0.80  # a matte white plastic plate
INK_ALBEDO = 0.03  # printed black
PAPER_ALBEDO = 0.85  # the ChArUco board's paper
WHITE_CARD_ALBEDO = 0.90  # a matte white card (e.g. a PTFE or barium-sulphate-coated board)

# ColorChecker Classic, CIELAB under D50 (2° observer), the post-2005 formulation:
# X-Rite's published reference values as compiled by Imatest
# ("Lab-data-Iluminate-D65-D50-spectro.xls"); OpenCV's ccm module uses the same figures.
# Patch order: rows of six from the top-left (dark skin) to the bottom-right (black).
COLORCHECKER_NAMES = (
    "dark skin", "light skin", "blue sky", "foliage", "blue flower", "bluish green",
    "orange", "purplish blue", "moderate red", "purple", "yellow green", "orange yellow",
    "blue", "green", "red", "yellow", "magenta", "cyan",
    "white 9.5", "neutral 8", "neutral 6.5", "neutral 5", "neutral 3.5", "black 2",
)
COLORCHECKER_LAB_D50 = np.array(
    [
        [37.986, 13.555, 14.059], [65.711, 18.130, 17.810], [49.927, -4.880, -21.925],
        [43.139, -13.095, 21.905], [55.112, 8.844, -25.399], [70.719, -33.397, -0.199],
        [62.661, 36.067, 57.096], [40.020, 10.410, -45.964], [51.124, 48.239, 16.248],
        [30.325, 22.976, -21.587], [72.532, -23.709, 57.255], [71.941, 19.363, 67.857],
        [28.778, 14.179, -50.297], [55.261, -38.342, 31.370], [42.101, 53.378, 28.190],
        [81.733, 4.039, 79.819], [51.935, 49.986, -14.574], [51.038, -28.631, -28.638],
        [96.539, -0.425, 1.186], [81.257, -0.638, -0.335], [66.766, -0.734, -0.504],
        [50.867, -0.153, -0.270], [35.656, -0.421, -1.231], [20.461, -0.079, -0.973],
    ]
)


def colorchecker_linear_srgb() -> np.ndarray:
    """The 24 patches as linear-sRGB reflectances (Bradford D50 -> D65), clipped at 0."""
    return np.clip(lab_d50_to_linear_srgb(COLORCHECKER_LAB_D50), 0.0, None)


@dataclass(frozen=True)
class Target:
    """A flat, matte target: its albedo texture and physical size."""

    name: str
    albedo: np.ndarray  # (rows, cols, 3) float32, linear sRGB
    size_mm: tuple[float, float]  # width (x), height (y)

    @property
    def texel_mm(self) -> tuple[float, float]:
        rows, cols = self.albedo.shape[:2]
        return self.size_mm[0] / cols, self.size_mm[1] / rows

    def lookup(self, x_mm: np.ndarray, y_mm: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Albedo (…, 3) at target-frame points (…), and a mask of points on the target.

        Bilinear between texel centres; `x_mm`, `y_mm` share one shape (for example an
        image's H × W), which keeps cv2.remap's fast 2-D path.
        """
        tx, ty = self.texel_mm
        col = ((x_mm + self.size_mm[0] / 2) / tx - 0.5).astype(np.float32)
        row = ((self.size_mm[1] / 2 - y_mm) / ty - 0.5).astype(np.float32)
        inside = (np.abs(x_mm) <= self.size_mm[0] / 2) & (np.abs(y_mm) <= self.size_mm[1] / 2)
        return bilinear(self.albedo, col, row), inside

    def prefiltered(self, sigma_mm: float) -> "Target":
        """The target seen through a Gaussian footprint of `sigma_mm`.

        Point-sampling a sharp texture puts each edge at the nearest pixel centre (up to
        half a pixel off); blurring the texture by about the pixel's footprint first
        makes every pixel the footprint-weighted mean, so edges land where they are.
        """
        tx, ty = self.texel_mm
        if sigma_mm <= 0 or min(self.albedo.shape[:2]) < 4:
            return self
        blurred = cv2.GaussianBlur(self.albedo, (0, 0), sigmaX=sigma_mm / tx, sigmaY=sigma_mm / ty, borderType=cv2.BORDER_REPLICATE)
        return Target(self.name, blurred, self.size_mm)


    def prefiltered_cov(self, cov_mm: np.ndarray) -> "Target":
        """The target seen through a Gaussian footprint of covariance `cov_mm` (2 × 2, mm², x right, y up).

        A pixel's footprint on a tilted target is an ellipse, long across the view: an
        isotropic prefilter the size of the frontal footprint leaves oblique views
        point-sampled across the view, and an edge along the pixel rows then lands on the
        nearest pixel centre.
        """
        tx, ty = self.texel_mm
        c = np.asarray(cov_mm, float)
        # Texture columns follow +x, rows follow −y.
        cov = np.array([[c[0, 0] / tx**2, -c[0, 1] / (tx * ty)], [-c[0, 1] / (tx * ty), c[1, 1] / ty**2]])
        if min(self.albedo.shape[:2]) < 4 or np.max(np.linalg.eigvalsh(cov)) < 1e-4:
            return self
        sd = np.sqrt(np.diag(cov))
        rx, ry = (int(np.ceil(3.5 * v)) for v in sd)
        xx, yy = np.meshgrid(np.arange(-rx, rx + 1), np.arange(-ry, ry + 1))
        inv = np.linalg.inv(cov)
        k = np.exp(-0.5 * (inv[0, 0] * xx * xx + 2 * inv[0, 1] * xx * yy + inv[1, 1] * yy * yy))
        k = (k / k.sum()).astype(np.float32)
        blurred = cv2.filter2D(self.albedo, -1, k, borderType=cv2.BORDER_REPLICATE)
        return Target(self.name, blurred.reshape(self.albedo.shape), self.size_mm)


def _gray(img_u8: np.ndarray, black: float, white: float) -> np.ndarray:
    a = black + (white - black) * (img_u8.astype(np.float32) / 255.0)
    return np.repeat(a[..., None], 3, axis=2)


# --- the sample holder ------------------------------------------------------------------


@dataclass(frozen=True)
class MarkerLayout:
    """Where the holder's ArUco markers sit (sample frame, millimetres).

    Marker `ids[0]` is at the top-left corner of the holder (−x, +y), then clockwise:
    top-right, bottom-right, bottom-left. Each marker is upright (its top edge towards
    +y) and centred in the square corner band between the sample and the holder edge.
    """

    dictionary: str
    ids: tuple[int, int, int, int]
    size_mm: float
    centres_mm: tuple[tuple[float, float], ...]

    def corners_mm(self) -> dict[int, np.ndarray]:
        """Marker id -> (4, 3) corners in ArUco order (TL, TR, BR, BL as printed), z = 0."""
        s = self.size_mm / 2
        out = {}
        for mid, (cx, cy) in zip(self.ids, self.centres_mm):
            out[mid] = np.array([[cx - s, cy + s, 0], [cx + s, cy + s, 0], [cx + s, cy - s, 0], [cx - s, cy - s, 0]], float)
        return out


def marker_layout(rig) -> MarkerLayout:
    """The marker layout for a rig file's `sample` section."""
    sample = rig.sample
    m = sample.markers
    hw, hh = sample.holder_mm[0] / 2, sample.holder_mm[1] / 2
    sw, sh = sample.size_mm[0] / 2, sample.size_mm[1] / 2
    band_x, band_y = hw - sw, hh - sh
    if m.size_mm > min(band_x, band_y):
        raise ValueError(
            f"{rig.path or 'rig'}: sample.markers.size_mm ({m.size_mm}) does not fit in the holder's corner band "
            f"({band_x} × {band_y} mm between sample.size_mm and sample.holder_mm)"
        )
    cx, cy = (hw + sw) / 2, (hh + sh) / 2
    return MarkerLayout(
        dictionary=m.dictionary,
        ids=tuple(m.ids),  # type: ignore[arg-type]
        size_mm=m.size_mm,
        centres_mm=((-cx, cy), (cx, cy), (cx, -cy), (-cx, -cy)),
    )


def aruco_dictionary(name: str):
    if not (name.startswith("DICT_") and hasattr(cv2.aruco, name)):
        raise ValueError(f"sample.markers.dictionary: unknown ArUco dictionary {name!r} (e.g. DICT_4X4_50)")
    return cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))


def holder_target(rig, texel_mm: float = 0.1) -> Target:
    """The holder plate with its four markers (the fabric is drawn over its centre)."""
    layout = marker_layout(rig)
    dictionary = aruco_dictionary(layout.dictionary)
    w_mm, h_mm = rig.sample.holder_mm
    cols, rows = int(round(w_mm / texel_mm)), int(round(h_mm / texel_mm))
    plate = np.full((rows, cols), 255, np.uint8)
    cells = dictionary.markerSize + 2
    side = int(round(layout.size_mm / texel_mm))
    side -= side % cells  # whole texels per marker cell keep the edges crisp
    if side < cells:
        raise ValueError(f"sample.markers.size_mm {layout.size_mm} is too small for texel {texel_mm} mm")
    for mid, (cx, cy) in zip(layout.ids, layout.centres_mm):
        if mid >= dictionary.bytesList.shape[0]:
            raise ValueError(f"sample.markers.ids: id {mid} is not in {layout.dictionary}")
        img = cv2.aruco.generateImageMarker(dictionary, mid, side, borderBits=1)
        c0 = int(round((cx + w_mm / 2) / texel_mm - side / 2))
        r0 = int(round((h_mm / 2 - cy) / texel_mm - side / 2))
        plate[r0 : r0 + side, c0 : c0 + side] = img
    return Target("holder", _gray(plate, INK_ALBEDO, HOLDER_ALBEDO), (w_mm, h_mm))


# --- calibration targets ----------------------------------------------------------------


@dataclass(frozen=True)
class CharucoSpec:
    """The calibration board: 9 × 6 squares of 25 mm, 18 mm markers from DICT_5X5_100.

    A different dictionary from the holder's markers, so the two never get confused.
    """

    squares: tuple[int, int] = (9, 6)
    square_mm: float = 25.0
    marker_mm: float = 18.0
    dictionary: str = "DICT_5X5_100"

    def board(self):
        """The cv2.aruco.CharucoBoard (lengths in metres)."""
        return cv2.aruco.CharucoBoard(self.squares, self.square_mm / 1000, self.marker_mm / 1000, aruco_dictionary(self.dictionary))

    @property
    def size_mm(self) -> tuple[float, float]:
        return self.squares[0] * self.square_mm, self.squares[1] * self.square_mm

    def board_to_target(self, points_m: np.ndarray) -> np.ndarray:
        """OpenCV board coordinates (metres; origin top-left, y down, z into the board)
        to this module's target frame (millimetres; origin centre, y up, z out)."""
        p = np.asarray(points_m, float) * 1000
        w, h = self.size_mm
        return np.stack([p[..., 0] - w / 2, h / 2 - p[..., 1], -p[..., 2]], axis=-1)


def charuco_target(spec: CharucoSpec = CharucoSpec(), texel_mm: float = 0.1) -> Target:
    w, h = spec.size_mm
    px_per_square = int(round(spec.square_mm / texel_mm))
    size = (spec.squares[0] * px_per_square, spec.squares[1] * px_per_square)
    img = spec.board().generateImage(size, marginSize=0, borderBits=1)
    return Target("charuco", _gray(img, INK_ALBEDO, PAPER_ALBEDO), (w, h))


@dataclass(frozen=True)
class ColorCheckerSpec:
    """A ColorChecker Classic layout: 4 rows × 6 patches on a black card.

    Patches are `patch_mm` square with `gap_mm` between them (the real card has about
    40 mm patches on a 46 mm pitch, 279 × 216 mm overall); the default card is 300 × 202 mm.
    """

    patch_mm: float = 40.0
    gap_mm: float = 6.0
    border_mm: float = 12.0
    card_albedo: float = 0.035

    @property
    def size_mm(self) -> tuple[float, float]:
        return (
            6 * self.patch_mm + 5 * self.gap_mm + 2 * self.border_mm,
            4 * self.patch_mm + 3 * self.gap_mm + 2 * self.border_mm,
        )

    def patch_centres_mm(self) -> np.ndarray:
        """(24, 2) patch centres in the target frame, in patch order."""
        w, h = self.size_mm
        pitch = self.patch_mm + self.gap_mm
        out = []
        for r in range(4):
            for c in range(6):
                x = -w / 2 + self.border_mm + self.patch_mm / 2 + c * pitch
                y = h / 2 - self.border_mm - self.patch_mm / 2 - r * pitch
                out.append((x, y))
        return np.array(out)


def colorchecker_target(spec: ColorCheckerSpec = ColorCheckerSpec(), texel_mm: float = 0.25) -> Target:
    w, h = spec.size_mm
    cols, rows = int(round(w / texel_mm)), int(round(h / texel_mm))
    tex = np.full((rows, cols, 3), spec.card_albedo, np.float32)
    colours = colorchecker_linear_srgb()
    half = spec.patch_mm / 2
    for (x, y), rgb in zip(spec.patch_centres_mm(), colours):
        c0 = int(round((x - half + w / 2) / texel_mm))
        c1 = int(round((x + half + w / 2) / texel_mm))
        r0 = int(round((h / 2 - y - half) / texel_mm))
        r1 = int(round((h / 2 - y + half) / texel_mm))
        tex[r0:r1, c0:c1] = rgb
    return Target("colorchecker", tex, (w, h))


def white_card_target(size_mm: tuple[float, float] = (400.0, 300.0), albedo: float = WHITE_CARD_ALBEDO) -> Target:
    """A uniform card larger than the field of view at 1 m (for flat fields)."""
    return Target("white", np.full((2, 2, 3), albedo, np.float32), size_mm)
