"""A camera's settings: read from libgphoto2's config tree or from a RAW's EXIF, checked.

Two readings of the same settings:

- `settings_from_config` takes the camera's configuration as libgphoto2's widget names
  and values (``{"expprogram": "M", "iso": "200", ...}``, what ``btfrig camera config``
  prints), as the ptp2 driver names them for Nikon bodies;
- `settings_from_exif` takes one RAW file's bytes (TIFF structure, shared by NEF and DNG):
  the EXIF tags ExposureTime, FNumber, ExposureProgram, PhotographicSensitivity and
  WhiteBalance (Exif 2.3 tag numbers), from IFD0 and the Exif IFD.

`check_settings` compares a reading with what the session needs (manual exposure, RAW,
fixed ISO, shutter and aperture equal to the rig file's, fixed white balance, manual
focus, room on the card, battery, remote timeout) and returns `CheckItem`s, each with
what to change on the camera. `settings_changed` compares one frame's EXIF with the
frame before it. docs/camera.md lists every message.
"""

from __future__ import annotations

import math
import re
import struct
from dataclasses import asdict, dataclass, field
from fractions import Fraction

# Nikon's D750 manual: a 14-bit lossless compressed NEF of its 24 MP sensor is ~29 MB;
# used for "card free space for the plan" until a frame of this session has been seen.
TYPICAL_RAW_BYTES = 30 * 2**20
BATTERY_REFUSE_PERCENT = 20
BATTERY_WARN_PERCENT = 50

# libgphoto2's widget names per setting (the ptp2 driver's names; first one found wins).
CONFIG_NAMES = {
    "exposure_program": ("expprogram", "exposureprogram", "autoexposuremode"),
    "image_quality": ("imagequality", "imageformat"),
    "iso": ("iso",),
    "iso_auto": ("autoiso", "isoauto"),
    "shutter": ("shutterspeed", "shutterspeed2"),
    "aperture": ("f-number", "aperture"),
    "white_balance": ("whitebalance",),
    "focus_mode": ("focusmode", "focusmode2"),
    "battery": ("batterylevel",),
    "remote_timeout": ("remotetimeout", "remoteontime"),
}


@dataclass
class CameraSettings:
    """One reading; None where the source did not report the setting."""

    exposure_program: str | None = None  # "M", "A", "S", "P", "Auto"...
    image_quality: str | None = None  # "NEF (Raw)", "JPEG Fine", "NEF+Fine"...
    iso: int | None = None  # None with iso_auto True: the camera picks
    iso_auto: bool | None = None
    shutter_s: float | None = None  # None: bulb or not reported
    aperture_f: float | None = None
    white_balance: str | None = None  # "Auto", "Daylight", "Preset manual"...
    focus_mode: str | None = None  # "Manual", "AF-S", "AF-C", "AF-A"
    battery_percent: int | None = None
    remote_timeout_s: float | None = None
    free_bytes: int | None = None  # on the card (libgphoto2's storage information)
    source: str = "config"  # "config" or "exif"
    raw: dict = field(default_factory=dict)  # what was read, as read (widget name -> value)

    def as_dict(self) -> dict:
        return asdict(self)


def _number(text: str) -> float | None:
    m = re.search(r"[-+]?\d+(?:\.\d+)?", text)
    return float(m.group()) if m else None


def parse_shutter(text: str) -> float | None:
    """"1/250", "0.5000s", "2", "30s" -> seconds; "Bulb"/"Time" -> None."""
    text = text.strip().lower().removesuffix("s").strip()
    if not text or text in ("bulb", "time", "x"):
        return None
    try:
        return float(Fraction(text))
    except (ValueError, ZeroDivisionError):
        return _number(text)


def parse_duration(text: str) -> float | None:
    """"10 min", "1 m", "30 s", "20 sec", "600" -> seconds."""
    value = _number(text)
    if value is None:
        return None
    low = text.lower()
    if "h" in low and "sh" not in low:
        return value * 3600
    if "min" in low or re.search(r"\d\s*m\b", low):
        return value * 60
    return value


def settings_from_config(values: dict[str, str], *, free_bytes: int | None = None) -> CameraSettings:
    """A `CameraSettings` from libgphoto2 widget values (see the module docstring)."""
    def pick(key: str) -> str | None:
        for name in CONFIG_NAMES[key]:
            if name in values and values[name] is not None:
                return str(values[name])
        return None

    s = CameraSettings(source="config", free_bytes=free_bytes,
                       raw={n: values[n] for names in CONFIG_NAMES.values() for n in names if n in values})
    s.exposure_program = pick("exposure_program")
    s.image_quality = pick("image_quality")
    iso = pick("iso")
    if iso is not None:
        s.iso = None if "auto" in iso.lower() else (int(_number(iso)) if _number(iso) else None)
        s.iso_auto = "auto" in iso.lower()
    auto = pick("iso_auto")
    if auto is not None:
        s.iso_auto = bool(s.iso_auto) or auto.strip().lower() in ("on", "1", "true", "yes")
    if (shutter := pick("shutter")) is not None:
        s.shutter_s = parse_shutter(shutter)
    if (ap := pick("aperture")) is not None:
        s.aperture_f = _number(ap)
    s.white_balance = pick("white_balance")
    s.focus_mode = pick("focus_mode")
    if (bat := pick("battery")) is not None and _number(bat) is not None:
        s.battery_percent = int(_number(bat))
    if (rt := pick("remote_timeout")) is not None:
        s.remote_timeout_s = parse_duration(rt)
    return s


# --- EXIF of a RAW ------------------------------------------------------------------------

_EXPOSURE_TIME, _F_NUMBER, _EXPOSURE_PROGRAM, _ISO, _WHITE_BALANCE, _EXIF_IFD = (
    0x829A, 0x829D, 0x8822, 0x8827, 0xA403, 0x8769)
EXIF_PROGRAMS = {0: None, 1: "M", 2: "P", 3: "A", 4: "S", 5: "Creative", 6: "Action", 7: "Portrait", 8: "Landscape"}
EXIF_WHITE_BALANCE = {0: "Auto", 1: "Manual"}
_SIZES = {1: 1, 2: 1, 3: 2, 4: 4, 5: 8, 7: 1, 8: 2, 9: 4, 10: 8}


def _read_ifd(data: bytes, end: str, offset: int, wanted: set[int]) -> dict[int, object]:
    (count,) = struct.unpack_from(end + "H", data, offset)
    out: dict[int, object] = {}
    for i in range(count):
        entry = offset + 2 + 12 * i
        tag, typ, n, value = struct.unpack_from(end + "HHII", data, entry)
        if tag not in wanted or typ not in _SIZES or n < 1:
            continue
        where = entry + 8 if _SIZES[typ] * n <= 4 else value
        if typ in (5, 10):
            num, den = struct.unpack_from(end + ("II" if typ == 5 else "ii"), data, where)
            out[tag] = Fraction(num, den) if den else None
        elif typ == 3:
            out[tag] = struct.unpack_from(end + "H", data, where)[0]
        elif typ == 4:
            out[tag] = struct.unpack_from(end + "I", data, where)[0]
    return out


def settings_from_exif(data: bytes) -> CameraSettings:
    """The settings one RAW file was taken with (see the module docstring); ValueError
    when the bytes are not TIFF-structured."""
    if data[:2] == b"II":
        end = "<"
    elif data[:2] == b"MM":
        end = ">"
    else:
        raise ValueError("not a TIFF-structured RAW file")
    wanted = {_EXPOSURE_TIME, _F_NUMBER, _EXPOSURE_PROGRAM, _ISO, _WHITE_BALANCE, _EXIF_IFD}
    (ifd0,) = struct.unpack_from(end + "I", data, 4)
    tags = _read_ifd(data, end, ifd0, wanted)
    if isinstance(tags.get(_EXIF_IFD), int):
        tags.update(_read_ifd(data, end, int(tags[_EXIF_IFD]), wanted - {_EXIF_IFD}))
    s = CameraSettings(source="exif")
    if isinstance(tags.get(_EXPOSURE_TIME), Fraction):
        s.shutter_s = float(tags[_EXPOSURE_TIME])
    if isinstance(tags.get(_F_NUMBER), Fraction):
        s.aperture_f = round(float(tags[_F_NUMBER]), 2)
    if _EXPOSURE_PROGRAM in tags:
        s.exposure_program = EXIF_PROGRAMS.get(int(tags[_EXPOSURE_PROGRAM]), str(tags[_EXPOSURE_PROGRAM]))
    if _ISO in tags:
        s.iso = int(tags[_ISO])
    if _WHITE_BALANCE in tags:
        s.white_balance = EXIF_WHITE_BALANCE.get(int(tags[_WHITE_BALANCE]), str(tags[_WHITE_BALANCE]))
    s.raw = {f"0x{k:04X}": str(v) for k, v in tags.items() if k != _EXIF_IFD}
    return s


FRAME_KEYS = ("exposure_program", "iso", "shutter_s", "aperture_f", "white_balance")


def settings_changed(before: CameraSettings, after: CameraSettings) -> list[str]:
    """What differs between two frames' EXIF, e.g. ["iso 100 -> 400"] (unreported: skipped)."""
    out = []
    for key in FRAME_KEYS:
        a, b = getattr(before, key), getattr(after, key)
        if a is None or b is None:
            continue
        if isinstance(a, float) and isinstance(b, float) and math.isclose(a, b, rel_tol=1e-3):
            continue
        if a != b:
            out.append(f"{key} {a} -> {b}")
    return out


# --- the check before the first move -------------------------------------------------------


@dataclass(frozen=True)
class CheckItem:
    """One line of the camera check. level: "ok", "warn" (the session may run) or
    "refuse" (it may not, until the camera is changed)."""

    key: str
    level: str
    message: str

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Expected:
    """What the session needs from the camera (from the rig file and the plan)."""

    shutter_s: float
    frames: int  # shots the plan takes (captures and darks, retakes aside)
    iso: int | None = None  # None: any fixed ISO
    aperture_f: float | None = None  # None: any fixed aperture
    session_s: float | None = None  # how long the plan runs (for the remote timeout)


def _is_manual_focus(mode: str) -> bool:
    low = mode.strip().lower()
    return low in ("manual", "mf", "m") or low.startswith("manual")


def check_settings(s: CameraSettings, want: Expected) -> list[CheckItem]:
    """The camera check (see the module docstring); every setting gets one item."""
    items: list[CheckItem] = []

    def add(key: str, level: str, message: str) -> None:
        items.append(CheckItem(key, level, message))

    def unknown(key: str, what: str, todo: str) -> None:
        add(key, "refuse", f"{what}: the camera does not report it; {todo}")

    prog = s.exposure_program
    if prog is None:
        unknown("exposure_program", "exposure mode", "set the mode dial to M and check the camera is a supported body")
    elif prog.strip().upper() not in ("M", "MANUAL"):
        add("exposure_program", "refuse", f"exposure mode is {prog}: turn the mode dial to M (manual)")
    else:
        add("exposure_program", "ok", "exposure mode M (manual)")

    q = s.image_quality
    if q is None:
        unknown("image_quality", "image quality", "set Shooting menu > Image quality to NEF (RAW)")
    elif "nef" not in q.lower() and "raw" not in q.lower():
        add("image_quality", "refuse", f"image quality is {q}: set Shooting menu > Image quality to NEF (RAW)")
    elif "+" in q or "jpeg" in q.lower() or "fine" in q.lower() or "normal" in q.lower() or "basic" in q.lower():
        add("image_quality", "warn", f"image quality is {q}: a JPEG is written with each RAW; NEF (RAW) alone "
                                     "saves card space and buffer")
    else:
        add("image_quality", "ok", f"image quality {q}")

    if s.iso_auto:
        add("iso", "refuse", "ISO is automatic: set Shooting menu > ISO sensitivity settings > "
                             "Auto ISO sensitivity control to OFF")
    elif s.iso is None:
        unknown("iso", "ISO", "set a fixed ISO (Shooting menu > ISO sensitivity settings)")
    elif want.iso is not None and s.iso != want.iso:
        add("iso", "refuse", f"ISO is {s.iso}, the rig file says {want.iso}: set ISO {want.iso}")
    else:
        add("iso", "ok", f"ISO {s.iso} (fixed)")

    if s.shutter_s is None:
        unknown("shutter", "shutter speed", f"set the shutter speed to {_shutter_text(want.shutter_s)}")
    elif not math.isclose(s.shutter_s, want.shutter_s, rel_tol=0.02):
        add("shutter", "refuse", f"shutter speed is {_shutter_text(s.shutter_s)}, the rig file's "
                                 f"camera.exposure_s is {_shutter_text(want.shutter_s)}: turn the main "
                                 "command dial until it shows that time")
    else:
        add("shutter", "ok", f"shutter speed {_shutter_text(s.shutter_s)}")

    if s.aperture_f is None:
        unknown("aperture", "aperture", "use a lens with a CPU (aperture reported) and set the aperture")
    elif want.aperture_f is not None and not math.isclose(s.aperture_f, want.aperture_f, rel_tol=0.02):
        add("aperture", "refuse", f"aperture is f/{s.aperture_f:g}, the rig file says f/{want.aperture_f:g}: "
                                  "turn the sub-command dial")
    else:
        add("aperture", "ok", f"aperture f/{s.aperture_f:g}")

    wb = s.white_balance
    if wb is None:
        unknown("white_balance", "white balance", "set a fixed white balance (not Auto)")
    elif wb.strip().lower().startswith("auto"):
        add("white_balance", "refuse", f"white balance is {wb}: set Shooting menu > White balance to a fixed "
                                       "value (Direct sunlight, or a preset measured under the rig's lamp)")
    else:
        add("white_balance", "ok", f"white balance {wb} (fixed)")

    fm = s.focus_mode
    if fm is None:
        if s.source == "config":
            unknown("focus_mode", "focus mode", "set the focus-mode selector on the body to M and the lens to M")
    elif not _is_manual_focus(fm):
        add("focus_mode", "refuse", f"focus mode is {fm}: set the focus-mode selector (front of the body, by "
                                    "the lens) to M, and the lens switch to M")
    else:
        add("focus_mode", "ok", "focus manual")

    need = want.frames * TYPICAL_RAW_BYTES
    if s.free_bytes is None:
        add("card", "warn", f"card free space not reported: make sure the card holds {want.frames} RAW frames "
                            f"({need / 2**30:.1f} GiB)")
    elif s.free_bytes < need:
        add("card", "refuse", f"the card has {s.free_bytes / 2**30:.1f} GiB free, the plan's {want.frames} frames "
                              f"need about {need / 2**30:.1f} GiB: use an empty or larger card")
    else:
        add("card", "ok", f"card {s.free_bytes / 2**30:.1f} GiB free ({want.frames} frames need {need / 2**30:.1f} GiB)")

    b = s.battery_percent
    if b is None:
        add("battery", "warn", "battery level not reported: use the mains adapter (EH-5b + EP-5A) or a full battery")
    elif b < BATTERY_REFUSE_PERCENT:
        add("battery", "refuse", f"battery at {b} %: charge it or use the mains adapter (EH-5b + EP-5A)")
    elif b < BATTERY_WARN_PERCENT:
        add("battery", "warn", f"battery at {b} %: it may not last the session; use the mains adapter")
    else:
        add("battery", "ok", f"battery {b} %")

    rt = s.remote_timeout_s
    if rt is None:
        add("remote_timeout", "warn", "remote-mode timeout not reported: set Custom setting c5 "
                                      "(Remote on duration (ML-L3)) to its longest, 15 min")
    elif want.session_s is not None and rt < 15 * 60 - 1:
        add("remote_timeout", "warn", f"remote-mode timeout is {rt / 60:g} min: a pause longer than that ends "
                                      "remote mode; set Custom setting c5 to 15 min")
    else:
        add("remote_timeout", "ok", f"remote-mode timeout {rt / 60:g} min")
    return items


def _shutter_text(seconds: float) -> str:
    if seconds < 1 and seconds > 0 and abs(1 / seconds - round(1 / seconds)) < 1e-6:
        return f"1/{round(1 / seconds)} s"
    return f"{seconds:g} s"


def refused(items: list[CheckItem]) -> list[CheckItem]:
    return [i for i in items if i.level == "refuse"]
