"""Bottom-up saliency after Itti, Koch and Niebur (1998), as the SaliencyToolbox builds it.

The stages and their constants follow Walther and Koch's SaliencyToolbox 2.3 (Walther and
Koch 2006) with its default parameters, so that its saliency maps, conspicuity maps and
first fixations can be compared with ours (docs/iqm.md, tests/test_iqm_agreement.py):

1. Features on display values in [0, 1]: intensity ``0.2989 R + 0.587 G + 0.114 B``;
   colour opponency ``RG = (r - g) / I`` and ``BY = (b - min(r, g)) / I`` with
   ``I = max(r, g, b)``, zero where ``I < 0.1`` (the toolbox's opponency, after Walther and
   Koch 2006, *not* Itti et al.'s broadly tuned R, G, B, Y channels).
2. Dyadic pyramids (levels counted from 1, level 1 the image): the 7-tap filter
   ``[1 5 10 10 5 1 1] / 33`` in both directions, with the filter renormalised where it
   runs over the border (energy preservation), then every other sample kept.
3. Orientation: Gabor filters of period 7 px, sigma 2.333 px, round envelope, 9x9, zero
   mean and unit energy, at 0, 45, 90 and 135 degrees, phases 0 and 90; the energy is
   ``|even| + |odd|``, on intensity levels 3 to 9.
4. Centre-surround: every level brought to the size of level 5 (the map level: 1/16 of
   the image) by nearest-neighbour sampling, then ``|F(c) - F(s)|`` for c in {3, 4, 5}
   and s = c + {3, 4}: 6 maps per pyramid; borders faded linearly over
   ``round(max(map size) / 20)`` cells.
5. Normalisation N(.), iterative (Itti and Koch 2000, 2001): rescale to [0, 10], then 3
   times ``M <- [M + M * G_ex - M * G_inh - 0.02 max(M)]+`` with Gaussian excitation
   (sigma 2 % of the map's larger side, gain 0.5 per axis) and inhibition (25 %, gain 1.5
   per axis), both truncated to half the map's smaller side and renormalised at the
   borders.
6. Combination: the 6 normalised maps of a pyramid are summed and normalised again;
   colour's two and orientation's four pyramid sums are added and normalised once more
   into conspicuity maps; each is weighted by ``w / (pyramids) / (features)``, they are
   summed and the sum normalised to [0, 2] (grey images have no colour feature).

`fixations` reads the first N fixations from the map by winner-take-all with inhibition
of return: the toolbox simulates a leaky integrate-and-fire network whose first winner is
the map's maximum; its later fixations use a shape-based inhibition we do not model
(we inhibit a disc, the toolbox's 'disk' alternative), so only the first is compared.

This is not OpenCV's ``StaticSaliencyFineGrained`` (Montabone and Soto 2010).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from btfrig.iqm._validate import as_image, data_range_for, require_min_size

CENTRE_LEVELS = (3, 4, 5)  # counted from 1, as the toolbox counts (minLevel..maxLevel)
DELTAS = (3, 4)  # minDelta..maxDelta
MAP_LEVEL = 5  # feature and conspicuity maps live at the size of this level
TOP_LEVEL = max(CENTRE_LEVELS) + max(DELTAS)  # 9
MIN_SIDE = 2 ** (TOP_LEVEL - 1)  # level 9 still has one sample per 256 px
ORIENTATIONS_DEG = (0.0, 45.0, 90.0, 135.0)
PYRAMID_FILTER = np.float32([1, 5, 10, 10, 5, 1, 1]) / np.float32(33.0)
GABOR_PERIOD, GABOR_SIGMA, GABOR_SIZE = 7.0, 2.3333, 9
COLOUR_LUMINANCE_FLOOR = 0.1  # hue is undefined below this max(r, g, b)
ITERATIONS = 3
EXCITATION_WIDTH, INHIBITION_WIDTH = 0.02, 0.25  # sigma over the map's larger side
EXCITATION_GAIN, INHIBITION_GAIN = 0.5, 1.5  # per axis
GLOBAL_INHIBITION = 0.02  # of the map's maximum, each iteration
FEATURE_FLOOR = 1e-6  # a map below this everywhere is float rounding, not a feature


@dataclass(frozen=True)
class SaliencyMaps:
    """Saliency and conspicuity maps at the map level (1/16 of the image size).

    Attributes
    ----------
    saliency : float32 array (h, w)
        The saliency map on the toolbox's scale (normalised to [0, 2], then N(.)).
    intensity, colour, orientation : float32 array (h, w)
        The weighted conspicuity maps whose sum gave `saliency` before its last
        normalisation; `colour` is all zeros for a grey image.
    cell : (float, float)
        Image pixels per map cell, (rows, columns).
    """

    saliency: np.ndarray
    intensity: np.ndarray
    colour: np.ndarray
    orientation: np.ndarray
    cell: tuple[float, float]


def saliency(image, *, data_range: float | None = None, normalization: str = "iterative",
             weights: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> np.ndarray:
    """Saliency map of `image` at the image's size, scaled to [0, 1].

    Itti, Koch and Niebur's model with the SaliencyToolbox's stages and defaults (see
    the module docstring); `saliency_maps` gives the maps at their own size.

    Parameters
    ----------
    image : array (H, W) or (H, W, 3)
        RGB (or grey) display values; at least 256 pixels on each side, so that the
        pyramid reaches level 9.
    data_range : float, optional
        Value of full white; implied by integer dtypes, required for floats.
    normalization : {"iterative", "maxima"}, default "iterative"
        The map normalisation N(.): the iterative competition of Itti and Koch (2000,
        2001; the toolbox's default), or the local-maxima weighting of Itti et al. (1998).
    weights : (float, float, float), default (1, 1, 1)
        Weights of the intensity, colour and orientation conspicuity maps.

    Returns
    -------
    float32 array (H, W)
        Saliency scaled to [0, 1], bilinearly enlarged from the map level (all zeros for
        an image without any contrast).

    References
    ----------
    Itti, L., Koch, C., Niebur, E. (1998). A model of saliency-based visual attention for
    rapid scene analysis. *IEEE Trans. PAMI* 20(11), 1254-1259.
    Itti, L., Koch, C. (2000). A saliency-based search mechanism for overt and covert
    shifts of visual attention. *Vision Research* 40(10-12), 1489-1506.
    Walther, D., Koch, C. (2006). Modeling attention to salient proto-objects. *Neural
    Networks* 19(9), 1395-1407 (the SaliencyToolbox).

    Examples
    --------
    >>> import numpy as np
    >>> image = np.full((256, 256), 60, np.uint8)
    >>> image[100:116, 180:196] = 250          # one bright square
    >>> result = saliency(image)
    >>> result.shape, float(result.max())
    ((256, 256), 1.0)
    >>> row, col = np.unravel_index(np.argmax(result), result.shape)
    >>> bool(abs(row - 108) <= 16 and abs(col - 188) <= 16)
    True
    """
    array = as_image(image, name="image")
    maps = _maps(array, data_range, normalization, weights)
    full = cv2.resize(maps.saliency, (array.shape[1], array.shape[0]), interpolation=cv2.INTER_LINEAR)
    return _to_unit(full)


def saliency_maps(image, *, data_range: float | None = None, normalization: str = "iterative",
                  weights: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> SaliencyMaps:
    """The saliency map and the three conspicuity maps at the map level (level 5).

    Parameters are those of `saliency`. For a 512x512 image the maps are 32x32, the
    toolbox's own map size, on its scale.

    Examples
    --------
    >>> import numpy as np
    >>> image = np.zeros((512, 512, 3), np.uint8)
    >>> image[..., 1] = 160                    # a green field...
    >>> image[200:232, 300:332] = (220, 30, 30)  # ...with one red square
    >>> maps = saliency_maps(image)
    >>> maps.saliency.shape, maps.cell
    ((32, 32), (16.0, 16.0))
    >>> [int(v) for v in np.unravel_index(np.argmax(maps.colour), maps.colour.shape)]
    [13, 19]
    """
    array = as_image(image, name="image")
    return _maps(array, data_range, normalization, weights)


def fixations(image, count: int = 5, *, data_range: float | None = None, normalization: str = "iterative",
              weights: tuple[float, float, float] = (1.0, 1.0, 1.0),
              inhibition_radius: float | None = None) -> list[tuple[int, int]]:
    """The first `count` fixations: winner-take-all with inhibition of return.

    The winner is the saliency map's maximum (the first neuron of the toolbox's
    integrate-and-fire WTA network to fire); a disc around it is then inhibited and the
    next maximum wins. The toolbox inhibits the segmented shape of the winning feature
    instead, so fixations after the first may differ from its.

    Parameters
    ----------
    image, data_range, normalization, weights
        As for `saliency`.
    count : int, default 5
        Number of fixations.
    inhibition_radius : float, optional
        Radius of the inhibited disc in image pixels; default a twelfth of the image's
        larger side (half the toolbox's focus of attention, ``foaSize = max(H, W) / 6``).

    Returns
    -------
    list of (row, col)
        Image pixel coordinates (0-based) of the centres of the winning map cells.

    Examples
    --------
    >>> import numpy as np
    >>> image = np.full((512, 512), 40, np.uint8)
    >>> image[80:112, 80:112] = 250            # brightest square
    >>> image[380:412, 300:332] = 170          # a dimmer one
    >>> [(int(r) // 64, int(c) // 64) for r, c in fixations(image, 2)]
    [(1, 1), (6, 4)]
    """
    if not isinstance(count, (int, np.integer)) or count < 1:
        raise ValueError(f"count must be a positive integer, got {count!r}")
    array = as_image(image, name="image")
    maps = _maps(array, data_range, normalization, weights)
    if inhibition_radius is None:
        inhibition_radius = max(array.shape[:2]) / 12.0
    elif not (np.isfinite(inhibition_radius) and inhibition_radius > 0):
        raise ValueError(f"inhibition_radius must be a positive number of pixels, got {inhibition_radius!r}")
    current = maps.saliency.astype(np.float64, copy=True)
    rows, cols = np.mgrid[:current.shape[0], :current.shape[1]]
    cell_r, cell_c = maps.cell
    out = []
    for _ in range(int(count)):
        r, c = np.unravel_index(int(np.argmax(current)), current.shape)
        out.append((int(round((r + 0.5) * cell_r - 0.5)), int(round((c + 0.5) * cell_c - 0.5))))
        inside = np.hypot((rows - r) * cell_r, (cols - c) * cell_c) <= inhibition_radius
        current[inside] = -np.inf if np.isfinite(current[~inside]).any() else current[inside]
    return out


def _maps(array: np.ndarray, data_range, normalization: str, weights) -> SaliencyMaps:
    require_min_size(array, MIN_SIDE, what="the 9-level saliency pyramid")
    if normalization not in _NORMALIZERS:
        raise ValueError(f"normalization must be one of {sorted(_NORMALIZERS)}, got {normalization!r}")
    if len(weights) != 3 or not all(np.isfinite(w) and w >= 0 for w in weights) or sum(weights) <= 0:
        raise ValueError(f"weights must be three non-negative numbers, not all zero; got {weights!r}")
    normalize = _NORMALIZERS[normalization]
    scale = data_range_for(array, data_range)
    intensity, rg, by = _planes(array, scale)
    if rg is None:
        intensity_pyr = _pyramid(intensity)
    else:  # the three features through one 3-channel pyramid
        stacked = _pyramid(cv2.merge([intensity, rg, by]))
        # Only the levels centre-surround and the Gabor filters read are split (3 and up):
        # splitting the full-size levels would copy 25 MB for nothing at 1080p.
        first = min(CENTRE_LEVELS) - 1
        intensity_pyr, rg_pyr, by_pyr = ([None] * first + [np.ascontiguousarray(level[:, :, k]) for level in stacked[first:]]
                                         for k in range(3))
    map_shape = intensity_pyr[MAP_LEVEL - 1].shape
    cell = (array.shape[0] / map_shape[0], array.shape[1] / map_shape[1])
    if all(plane is None or float(plane.max()) - float(plane.min()) <= FEATURE_FLOOR for plane in (intensity, rg, by)):
        # No contrast at all: the Gabor filters' zero padding would still see the image's
        # edges (as the toolbox's do); a uniform image has nothing salient.
        zeros = np.zeros(map_shape, np.float32)
        return SaliencyMaps(zeros, zeros, zeros, zeros, cell=cell)

    pyramids = {"intensity": [intensity_pyr]}
    if rg is not None:
        pyramids["colour"] = [rg_pyr, by_pyr]
    pyramids["orientation"] = [_gabor_pyramid(intensity_pyr, theta) for theta in ORIENTATIONS_DEG]
    # Every centre-surround map of every pyramid, normalised together as one stack;
    # then each pyramid's 6 maps summed, and those sums normalised again.
    stack = np.stack([m for group in pyramids.values() for pyr in group for m in _centre_surround(pyr, map_shape)])
    per_pyramid = len(CENTRE_LEVELS) * len(DELTAS)
    normalised = normalize(stack, (0.0, 10.0))
    sums = normalize(normalised.reshape(-1, per_pyramid, *map_shape).sum(axis=1), None)

    conspicuity = {name: np.zeros(map_shape, np.float32) for name in ("intensity", "colour", "orientation")}
    start = 0
    for (name, group), weight in zip(pyramids.items(), [weights[0]] + ([weights[1]] if rg is not None else [])
                                     + [weights[2]]):
        own = sums[start:start + len(group)]
        start += len(group)
        cm = own[0] if len(group) == 1 else normalize(own.sum(axis=0)[None], None)[0]
        conspicuity[name] = (cm * (weight / len(group) / len(pyramids))).astype(np.float32)
    total = conspicuity["intensity"] + conspicuity["colour"] + conspicuity["orientation"]
    combined = normalize(total[None], (0.0, 2.0))[0]
    return SaliencyMaps(combined.astype(np.float32), conspicuity["intensity"], conspicuity["colour"],
                        conspicuity["orientation"], cell=cell)


def _planes(array: np.ndarray, scale: float):
    """Intensity and, for colour images, the RG and BY opponency planes (float32).

    Returns (intensity, rg, by); rg and by are None for a grey image. OpenCV does the
    arithmetic straight from the planes' own dtype (no full-size float copy first).
    """
    if array.ndim == 3:
        if array.shape[2] == 4:
            array = array[:, :, :3]
        elif array.shape[2] not in (1, 3):
            raise ValueError(f"image has {array.shape[2]} channels; expected 1, 3 (RGB) or 4 (RGBA)")
        if array.shape[2] == 1:
            array = array[:, :, 0]
    if array.dtype not in (np.uint8, np.uint16, np.float32):
        array = array.astype(np.float32)
    k = 1.0 / scale
    f32 = cv2.CV_32F
    if array.ndim == 2:
        return cv2.multiply(np.ascontiguousarray(array), k, dtype=f32), None, None
    r, g, b = cv2.split(np.ascontiguousarray(array))
    intensity = cv2.addWeighted(cv2.addWeighted(r, 0.2989 * k, g, 0.587 * k, 0.0, dtype=f32), 1.0, b, 0.114 * k,
                                0.0, dtype=f32)
    # The toolbox's RG = (r - g) / I and BY = (b - min(r, g)) / I with I = max(r, g, b),
    # zero where I < 0.1 (hue is undefined in the dark).
    brightest = cv2.max(cv2.max(r, g), b)
    if brightest.dtype == np.uint8:
        codes = np.arange(256, dtype=np.float32) * np.float32(k)
        table = np.zeros(256, np.float32)
        np.divide(np.float32(1.0), codes, out=table, where=codes >= np.float32(COLOUR_LUMINANCE_FLOOR))
        inverse = cv2.LUT(brightest, table.reshape(1, 256))
    else:
        lit = cv2.multiply(brightest, k, dtype=f32)
        inverse = np.zeros_like(lit)
        np.divide(np.float32(1.0), lit, out=inverse, where=lit >= np.float32(COLOUR_LUMINANCE_FLOOR))
    inverse *= np.float32(k)
    rg = cv2.multiply(cv2.subtract(r, g, dtype=f32), inverse)
    by = cv2.multiply(cv2.subtract(b, cv2.min(r, g), dtype=f32), inverse)
    return intensity, rg, by


def _inside_share(length: int, kernel: np.ndarray) -> np.ndarray:
    """Per sample along one axis: the kernel's weight that falls inside, over its total."""
    inside = cv2.filter2D(np.ones((length, 1), np.float32), cv2.CV_32F, kernel.reshape(-1, 1),
                          borderType=cv2.BORDER_CONSTANT)[:, 0]
    return inside / np.float32(kernel.sum())


def _reduce(image: np.ndarray) -> np.ndarray:
    """One pyramid step: the 7-tap filter, energy-preserving at the borders, every other sample.

    The vertical pass runs first and its odd rows are dropped as a strided view (OpenCV
    reads a row stride without a copy), so the horizontal pass filters only half the rows;
    its odd columns are then dropped. Each pass thus costs half of what filtering the whole
    image twice would. The border renormalisation touches only the few rows and columns
    the kernel overhangs, not the whole level. (H, W) or (H, W, C) float32.
    """
    kernel = PYRAMID_FILTER[::-1].copy()  # convolution order -> OpenCV's correlation
    height, width = image.shape[:2]
    down = cv2.filter2D(image, cv2.CV_32F, kernel.reshape(-1, 1), borderType=cv2.BORDER_CONSTANT)[::2]
    across = cv2.filter2D(down, cv2.CV_32F, kernel.reshape(1, -1), borderType=cv2.BORDER_CONSTANT)
    out = np.ascontiguousarray(across[:, ::2])
    _renormalise_borders(out, _inside_share(height, kernel)[::2], _inside_share(width, kernel)[::2])
    return out


def _renormalise_borders(level: np.ndarray, row_share: np.ndarray, col_share: np.ndarray) -> None:
    """Divide, in place, the samples whose kernel ran over the border by the share inside.

    The share is the outer product of the per-axis shares, and it is 1 away from the
    borders, so only the overhanging rows and columns need the division.
    """
    rows = np.flatnonzero(row_share < 1.0)
    cols = np.flatnonzero(col_share < 1.0)
    tail = (None,) * (level.ndim - 2)  # channels, if any, broadcast
    if rows.size:
        level[rows] /= (row_share[rows][:, None] * col_share[None, :])[(...,) + tail]
    if cols.size:
        inner = np.setdiff1d(np.arange(level.shape[0]), rows)
        level[np.ix_(inner, cols)] /= (row_share[inner][:, None] * col_share[cols][None, :])[(...,) + tail]


def _pyramid(image: np.ndarray) -> list[np.ndarray]:
    """Dyadic pyramid, levels 1..9 (list index = level - 1); channels, if any, are split last."""
    levels = [image]
    for _ in range(TOP_LEVEL - 1):
        levels.append(_reduce(levels[-1]))
    return levels


_GABOR_CACHE: dict[float, tuple[np.ndarray, np.ndarray]] = {}


def _gabor_pair(theta_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The toolbox's even and odd Gabor filters at `theta_deg`: zero mean, unit energy."""
    if theta_deg not in _GABOR_CACHE:
        half = GABOR_SIZE // 2
        y, x = np.mgrid[-half:half + 1, -half:half + 1].astype(np.float64)
        angle = np.deg2rad(theta_deg)
        major = x * np.cos(angle) - y * np.sin(angle)
        envelope = np.exp(-(x * x + y * y) / (2.0 * GABOR_SIGMA ** 2))
        pair = []
        for phase in (0.0, np.pi / 2):
            kernel = np.cos(2 * np.pi / GABOR_PERIOD * major + phase) * envelope
            kernel -= kernel.mean()
            pair.append((kernel / np.sqrt((kernel * kernel).sum())).astype(np.float32))
        _GABOR_CACHE[theta_deg] = (pair[0], pair[1])
    return _GABOR_CACHE[theta_deg]


def _gabor_pyramid(intensity_pyr: list[np.ndarray], theta_deg: float) -> list[np.ndarray | None]:
    """Gabor energy |even| + |odd| on the intensity levels centre-surround reads.

    Zero padding at the borders; the toolbox's energy correction divides a zero-mean
    kernel's (zero) sum there, which zeroes the rows within half a kernel of the top and
    bottom edges (away from the side columns), so those rows are zeroed here too.
    """
    half = GABOR_SIZE // 2
    out: list[np.ndarray | None] = [None] * TOP_LEVEL
    for level in range(min(CENTRE_LEVELS), TOP_LEVEL + 1):
        source = intensity_pyr[level - 1]
        energy = np.zeros_like(source)
        for kernel in _gabor_pair(theta_deg):
            response = cv2.filter2D(source, cv2.CV_32F, kernel[::-1, ::-1], borderType=cv2.BORDER_CONSTANT)
            energy += np.abs(response)
        if source.shape[0] > 2 * half and source.shape[1] > 2 * half:
            energy[:half, half:-half] = 0.0
            energy[-half:, half:-half] = 0.0
        out[level - 1] = energy
    return out


def _nearest(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Nearest-neighbour resize sampling source index floor((i + 0.5) * n_in / n_out)."""
    rows = np.minimum(((np.arange(shape[0]) + 0.5) * image.shape[0] / shape[0]).astype(int), image.shape[0] - 1)
    cols = np.minimum(((np.arange(shape[1]) + 0.5) * image.shape[1] / shape[1]).astype(int), image.shape[1] - 1)
    return image[np.ix_(rows, cols)]


def _centre_surround(pyramid: list, map_shape: tuple[int, int]) -> list[np.ndarray]:
    """|F(c) - F(s)| at the map size for every centre and surround, borders faded."""
    resized = {level: _nearest(pyramid[level - 1], map_shape)
               for level in range(min(CENTRE_LEVELS), TOP_LEVEL + 1)}
    border = int(np.floor(max(map_shape) / 20.0 + 0.5))  # MATLAB's round
    border = min(border, map_shape[0] // 2, map_shape[1] // 2)
    fade_rows = _fade(map_shape[0], border)
    fade_cols = _fade(map_shape[1], border)
    maps = []
    for c in CENTRE_LEVELS:
        for delta in DELTAS:
            feature = cv2.absdiff(resized[c], resized[c + delta])
            feature *= fade_rows[:, None]
            feature *= fade_cols[None, :]
            maps.append(feature)
    return maps


def _fade(length: int, border: int) -> np.ndarray:
    """Weights 1/(b+1), ..., b/(b+1) over `border` samples at both ends, 1 inside."""
    weights = np.ones(length, np.float32)
    ramp = np.arange(1, border + 1, dtype=np.float32) / np.float32(border + 1)
    if border:
        weights[:border] = ramp
        weights[-border:] = ramp[::-1]
    return weights


def _rescale(stack: np.ndarray, span: tuple[float, float] | None) -> np.ndarray:
    """Clamp at 0 and, unless `span` is None, map each map's [min, max] onto `span`."""
    current = np.maximum(stack, np.float32(0.0), dtype=np.float32)
    if span is None:
        return current
    low = current.min(axis=(1, 2), keepdims=True).astype(np.float64)
    high = current.max(axis=(1, 2), keepdims=True).astype(np.float64)
    extent = high - low
    flat = extent <= FEATURE_FLOOR  # a flat map: no feature here
    gain = np.where(flat, 0.0, (span[1] - span[0]) / np.where(flat, 1.0, extent)).astype(np.float32)
    offset = np.where(flat, 0.0, span[0] - low * gain).astype(np.float32)
    current *= gain
    current += offset
    return current


_DOG_CACHE: dict[tuple[int, int], tuple[np.ndarray, ...]] = {}


def _smoothing_matrix(length: int, kernel: np.ndarray) -> np.ndarray:
    """Zero-padded convolution along one axis as a matrix, rows renormalised to the kernel's sum.

    The renormalisation is the toolbox's energy preservation at the borders.
    """
    half = kernel.size // 2
    offsets = np.arange(length)[:, None] - np.arange(length)[None, :]
    matrix = np.where(np.abs(offsets) <= half, kernel[np.clip(offsets + half, 0, kernel.size - 1)], 0.0)
    return (matrix * (kernel.sum() / matrix.sum(axis=1, keepdims=True))).astype(np.float32)


def _dog_operators(shape: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """For `shape` maps: the excitation kernel and its inside shares per row and column,
    and the inhibition as row and column matrices (energy-preserving at the borders)."""
    if shape not in _DOG_CACHE:
        size = max(shape)
        max_half = max(0, min(shape) // 2 - 1)
        kernels = []
        for width, gain in ((EXCITATION_WIDTH, EXCITATION_GAIN), (INHIBITION_WIDTH, INHIBITION_GAIN)):
            sigma = size * width
            half = int(np.floor(sigma * np.sqrt(-2.0 * np.log(0.01))))  # down to 1 % of the peak
            if max_half > 0:
                half = min(half, max_half)
            offsets = np.arange(-half, half + 1, dtype=np.float64)
            kernels.append(gain / (sigma * np.sqrt(2 * np.pi)) * np.exp(-offsets ** 2 / (2 * sigma ** 2)))
        excitation = kernels[0].astype(np.float32)
        _DOG_CACHE[shape] = (excitation, _inside_share(shape[0], excitation), _inside_share(shape[1], excitation),
                             _smoothing_matrix(shape[0], kernels[1]),
                             np.ascontiguousarray(_smoothing_matrix(shape[1], kernels[1]).T))
    return _DOG_CACHE[shape]


def _smooth(stack: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """rows @ map @ cols for every map of the stack, as two single matrix products.

    The wide inhibition kernel spans most of the map, so dense products beat filtering.
    OpenCV's gemm, not NumPy's BLAS: these products are small (a few tens of MFLOP), and a
    multi-threaded BLAS spends more on waking and spinning its threads than on the work,
    which on a busy two-core machine made this step ten times slower.
    """
    count, height, width = stack.shape
    across = cv2.gemm(stack.reshape(count * height, width), cols, 1.0, None, 0.0).reshape(count, height, width)
    down = cv2.gemm(rows, np.ascontiguousarray(across.transpose(1, 0, 2).reshape(height, count * width)),
                    1.0, None, 0.0)
    return down.reshape(height, count, width).transpose(1, 0, 2)


def _excite(stack: np.ndarray, kernel: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The narrow excitation Gaussian on every map: one OpenCV call on the maps stacked with zero gaps."""
    count, height, width = stack.shape
    gap = kernel.size // 2
    tiled = np.zeros((count, height + gap, width), np.float32)
    tiled[:, :height] = stack
    out = cv2.sepFilter2D(tiled.reshape(count * (height + gap), width), cv2.CV_32F, kernel, kernel,
                          borderType=cv2.BORDER_CONSTANT)
    out = out.reshape(count, height + gap, width)[:, :height]
    return out / (rows[None, :, None] * cols[None, None, :])


def _normalize_iterative(stack: np.ndarray, span: tuple[float, float] | None) -> np.ndarray:
    """Itti and Koch (2000) N(.) on a stack of maps: self-excitation, wide and global inhibition."""
    current = _rescale(stack, span)
    height, width = current.shape[1:]
    excitation, ex_rows, ex_cols, inh_rows, inh_cols = _dog_operators((height, width))
    for _ in range(ITERATIONS):
        top = current.max(axis=(1, 2), keepdims=True)
        current = current + _excite(current, excitation, ex_rows, ex_cols) - _smooth(current, inh_rows, inh_cols)
        current -= np.float32(GLOBAL_INHIBITION) * top
        np.maximum(current, np.float32(0.0), out=current)
    return current


def _normalize_maxima(stack: np.ndarray, span: tuple[float, float] | None) -> np.ndarray:
    """Itti et al. (1998) N(.) on a stack of maps: weight by (max - mean other local maxima)^2."""
    out = _rescale(stack, span)
    for current in out:
        top = float(current.max())
        if top <= FEATURE_FLOOR:
            continue
        dilated = cv2.dilate(current, np.ones((3, 3), np.uint8), borderType=cv2.BORDER_REFLECT)
        peaks = current[(current == dilated) & (current > 0.1 * top)]
        others = np.sort(peaks)[:-1]  # every local maximum but the global one
        mean_other = float(others.mean()) if others.size else 0.0
        current *= np.float32(((top - mean_other) / top) ** 2)
    return out


_NORMALIZERS = {"iterative": _normalize_iterative, "maxima": _normalize_maxima}


def _to_unit(image: np.ndarray) -> np.ndarray:
    top = float(image.max())
    if top <= 0:
        return np.zeros(image.shape, np.float32)
    return (np.maximum(image, 0.0) * np.float32(1.0 / top)).astype(np.float32)
