"""Write a Bayer frame as a DNG (with pidng) and read its tags back.

The file carries what a RAW pipeline needs: the CFA pattern (RGGB), black and white
levels, a colour matrix (XYZ -> camera) and as-shot neutral, the exposure time, the
capture time, the camera's make and model, and a JSON `ImageDescription` with the
simulator's ground truth for the frame (pose, light, temperature, seed, frame number).

Nothing in the file depends on the wall clock: the capture time is a fixed simulated
epoch plus the simulated time, so the same inputs give the same bytes.
"""

from __future__ import annotations

import datetime as dt
import json
import struct
from fractions import Fraction
from pathlib import Path

import numpy as np
from pidng.core import RAW2DNG, DNGTags, Tag
from pidng.defs import CalibrationIlluminant, CFAPattern, DNGVersion, PhotometricInterpretation

from .colour import CameraColour

# Simulated time 0 is this instant (UTC); a capture at sim_time_s is stamped epoch + sim_time_s.
SIM_EPOCH = dt.datetime(2026, 1, 1, 0, 0, 0, tzinfo=dt.timezone.utc)
MAKE = "btfrig"


def _rational(x: float, max_den: int = 1_000_000) -> tuple[int, int]:
    f = Fraction(x).limit_denominator(max_den)
    return f.numerator, f.denominator


def _srational_matrix(m: np.ndarray) -> list[tuple[int, int]]:
    return [(int(round(v * 10000)), 10000) for v in np.asarray(m).ravel()]


_WHITE_BALANCE = (0xA403, (3, 2))  # Exif 2.3 WhiteBalance (SHORT): pidng has no name for it


def capture_datetime(sim_time_s: float) -> tuple[str, str]:
    """EXIF DateTime ("YYYY:MM:DD HH:MM:SS") and SubsecTime (milliseconds) of a capture."""
    stamp = SIM_EPOCH + dt.timedelta(seconds=float(sim_time_s))
    return stamp.strftime("%Y:%m:%d %H:%M:%S"), f"{stamp.microsecond // 1000:03d}"


def encode_dng(
    raw: np.ndarray,
    *,
    black_level: int,
    white_level: int,
    exposure_s: float,
    sim_time_s: float,
    model: str,
    colour: CameraColour,
    focal_length_mm: float,
    description: dict,
    settings: dict | None = None,
) -> bytes:
    """The DNG file's bytes for a (H, W) uint16 RGGB mosaic. `settings` (the body's menu,
    btfrig_sim.camera_menu): iso, f_number, exposure_program, white_balance for the EXIF."""
    settings = settings or {}
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise ValueError(f"raw frame must be a 2-D uint16 array, got {raw.dtype} {raw.shape}")
    h, w = raw.shape
    date, subsec = capture_datetime(sim_time_s)
    t = DNGTags()
    t.set(Tag.ImageWidth, w)
    t.set(Tag.ImageLength, h)
    t.set(Tag.TileWidth, w)
    t.set(Tag.TileLength, h)
    t.set(Tag.Orientation, 1)
    t.set(Tag.PhotometricInterpretation, PhotometricInterpretation.Color_Filter_Array)
    t.set(Tag.SamplesPerPixel, 1)
    t.set(Tag.BitsPerSample, 16)
    t.set(Tag.CFARepeatPatternDim, [2, 2])
    t.set(Tag.CFAPattern, CFAPattern.RGGB)
    t.set(Tag.BlackLevelRepeatDim, [1, 1])
    t.set(Tag.BlackLevel, [int(black_level)])
    t.set(Tag.WhiteLevel, [int(white_level)])
    t.set(Tag.ColorMatrix1, _srational_matrix(colour.xyz_to_camera))
    t.set(Tag.CalibrationIlluminant1, CalibrationIlluminant.D65)
    t.set(Tag.AsShotNeutral, [_rational(v) for v in colour.as_shot_neutral])
    t.set(Tag.BaselineExposure, [(0, 1)])
    t.set(Tag.Make, MAKE)
    t.set(Tag.Model, model)
    t.set(Tag.UniqueCameraModel, f"{MAKE} {model}")
    t.set(Tag.ExposureTime, [_rational(exposure_s)])
    t.set(Tag.FocalLength, [_rational(focal_length_mm)])
    t.set(Tag.PhotographicSensitivity, [int(settings.get("iso", 100))])
    if "f_number" in settings:
        t.set(Tag.FNumber, [_rational(float(settings["f_number"]))])
    if "exposure_program" in settings:
        t.set(Tag.ExposureProgram, [int(settings["exposure_program"])])
    if "white_balance" in settings:
        t.set(_WHITE_BALANCE, [int(settings["white_balance"])])
    t.set(Tag.DateTime, date)
    t.set(Tag.DateTimeOriginal, date)
    t.set(Tag.SubsecTimeOriginal, subsec)
    t.set(Tag.ImageDescription, json.dumps(description, sort_keys=True, separators=(",", ":")))
    t.set(Tag.DNGVersion, DNGVersion.V1_4)
    t.set(Tag.DNGBackwardVersion, DNGVersion.V1_2)
    writer = RAW2DNG()
    writer.options(t, path="", compress=False)
    return bytes(writer.convert(np.ascontiguousarray(raw)))


# --- reading tags back (TIFF IFD0; enough for our own files and for tests) -----------------

_TYPE_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 7: 1, 8: 2, 9: 4, 10: 8, 11: 4, 12: 8}
_TYPE_FMT = {1: "B", 3: "H", 4: "I", 7: "B", 8: "h", 9: "i", 11: "f", 12: "d"}


def read_tags(path: str | Path) -> dict[int, object]:
    """IFD0 tags of a little-endian TIFF/DNG: tag id -> str, tuple of numbers or Fractions."""
    data = Path(path).read_bytes()
    if data[:4] != b"II*\x00":
        raise ValueError(f"{path}: not a little-endian TIFF/DNG file")
    (ifd,) = struct.unpack_from("<I", data, 4)
    (count,) = struct.unpack_from("<H", data, ifd)
    tags: dict[int, object] = {}
    for i in range(count):
        tag, typ, n, val = struct.unpack_from("<HHII", data, ifd + 2 + 12 * i)
        size = _TYPE_SIZES.get(typ, 1) * n
        off = ifd + 2 + 12 * i + 8 if size <= 4 else val
        raw = data[off : off + size]
        if typ == 2:
            tags[tag] = raw.rstrip(b"\x00").decode("ascii", "replace")
        elif typ in (5, 10):
            fmt = "<%d%s" % (2 * n, "I" if typ == 5 else "i")
            v = struct.unpack(fmt, raw)
            tags[tag] = tuple(Fraction(v[2 * k], v[2 * k + 1]) for k in range(n))
        elif typ in _TYPE_FMT:
            tags[tag] = struct.unpack("<%d%s" % (n, _TYPE_FMT[typ]), raw)
        else:
            tags[tag] = raw
    return tags


def read_capture_info(path: str | Path) -> dict:
    """The metadata a pipeline needs from one of our DNGs, decoded."""
    tags = read_tags(path)
    info = {
        "make": tags.get(Tag.Make[0]),
        "model": tags.get(Tag.Model[0]),
        "exposure_s": float(tags[Tag.ExposureTime[0]][0]) if Tag.ExposureTime[0] in tags else None,
        "datetime_original": tags.get(Tag.DateTimeOriginal[0]),
        "subsec_time_original": tags.get(Tag.SubsecTimeOriginal[0]),
        "black_level": tags.get(Tag.BlackLevel[0], (None,))[0],
        "white_level": tags.get(Tag.WhiteLevel[0], (None,))[0],
    }
    desc = tags.get(Tag.ImageDescription[0])
    info["simulation"] = json.loads(desc) if isinstance(desc, str) and desc.startswith("{") else None
    return info
