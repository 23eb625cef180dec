"""The simulated camera's menus: what a technician set on the body, kept on its card.

A real D750 reports its settings over USB (libgphoto2's configuration tree). The
simulated camera is served to the host by libgphoto2's "Directory Browse" driver, which
has no configuration tree, so its settings live in a JSON file at the card's root
(`btfrig.camera.connection.CONFIG_FILE`), with libgphoto2's widget names and values for a
Nikon body (``{"expprogram": "M", "iso": "100", ...}``). The host reads that file beside
libgphoto2 (the driver lists only media files); its frames, card listing and free space
come through libgphoto2. The file is the body's state:

- every frame's EXIF carries the settings in force when its shutter opened (ISO,
  aperture, exposure program, white balance; the exposure time is the rig file's
  `camera.exposure_s`, the time the simulated body is exposed for);
- editing the file mid-session is a technician turning a dial; ``"dial_turns": {"N":
  {"iso": "400"}}`` in the overrides turns them after the body's N-th shot (the twin runs
  a rig's moves in simulated time, so shots can follow each other within milliseconds of
  wall time, too fast for a test to edit the file between two of them);
- remote mode (ML-L3) ends when no trigger came for `remotetimeout` of simulated time
  (Nikon's custom setting c5); from then on the body ignores the IR, as a real one does,
  until the file is written again (the technician re-arms remote mode). Only when the
  overrides name `remotetimeout`: the twin's idle clock runs faster than the rig's
  (`--speed`), so a host's wait for a late frame would otherwise end remote mode in
  simulated time where the real camera, waiting seconds, would not.

`--camera-config FILE` of ``btfrig sim serve`` overrides the defaults (a D750 set up as
docs/camera.md says) with the keys of FILE.
"""

from __future__ import annotations

import json
import os
from fractions import Fraction
from pathlib import Path

from btfrig.atomic_file import write_atomic
from btfrig.camera.connection import CONFIG_FILE
from btfrig.camera.settings import parse_duration
from btfrig.rig import Rig


def default_config(rig: Rig) -> dict[str, str]:
    """A D750 set up for the rig (docs/camera.md), as libgphoto2 would report it."""
    exposure = Fraction(rig.camera.exposure_s).limit_denominator(8000)
    shutter = f"{exposure.numerator}/{exposure.denominator}" if exposure < 1 else f"{float(exposure):g}"
    return {"cameramodel": rig.camera.model, "expprogram": "M", "imagequality": "NEF (Raw)", "iso": "100",
            "autoiso": "Off", "shutterspeed": shutter, "f-number": "f/8", "whitebalance": "Daylight",
            "focusmode": "Manual", "batterylevel": "100%", "remotetimeout": "15 min"}


EXIF_PROGRAM = {"M": 1, "P": 2, "A": 3, "S": 4}


class CameraMenu:
    """The body's settings on the card at `card_dir` (see the module docstring)."""

    def __init__(self, rig: Rig, card_dir: Path, *, overrides: dict | None = None) -> None:
        self.path = Path(card_dir) / CONFIG_FILE
        overrides = dict(overrides or {})
        self._turns = {int(after): {str(k): str(v) for k, v in values.items()}
                       for after, values in (overrides.pop("dial_turns", None) or {}).items()}
        self._shots = 0
        config = default_config(rig)
        config.update({str(k): str(v) for k, v in overrides.items()})
        self._stamp = 0
        write_atomic(self.path, (json.dumps(config, indent=1, sort_keys=True) + "\n").encode(), parents=True)
        self._stamp = self._mtime()
        self._last_trigger: float | None = None
        self.remote_mode = True
        self.times_out = "remotetimeout" in (overrides or {})
        self.values = config

    def _mtime(self) -> int:
        try:
            return os.stat(self.path).st_mtime_ns
        except OSError:  # the card went away: the body keeps the settings it had
            return self._stamp

    def current(self) -> dict[str, str]:
        """The settings now (the file read again if it changed: a dial was turned)."""
        stamp = self._mtime()
        if stamp != self._stamp:
            self._stamp = stamp
            self.remote_mode = True  # the technician was at the camera: remote mode set again
            self._last_trigger = None
            try:
                values = json.loads(self.path.read_text())
                if isinstance(values, dict):
                    self.values = {str(k): str(v) for k, v in values.items()}
            except (OSError, ValueError):
                pass  # half-edited: keep the settings before
        return self.values

    def accepts_trigger(self, sim_time_s: float) -> bool:
        """Whether the body takes a picture for an IR trigger at `sim_time_s`."""
        if self._shots in self._turns:  # the technician turns a dial before this shot
            turned = {**self.current(), **self._turns.pop(self._shots)}
            write_atomic(self.path, (json.dumps(turned, indent=1, sort_keys=True) + "\n").encode())
        self._shots += 1
        values = self.current()
        timeout = parse_duration(values["remotetimeout"]) if self.times_out and values.get("remotetimeout") else None
        if (self.remote_mode and timeout is not None and self._last_trigger is not None
                and sim_time_s - self._last_trigger > timeout):
            self.remote_mode = False
        if self.remote_mode:
            self._last_trigger = sim_time_s
        return self.remote_mode

    def exif(self) -> dict:
        """The settings as the EXIF values a frame carries (btfrig_sim.camera.dng)."""
        v = self.values
        out: dict = {}
        iso = v.get("iso", "")
        if iso.isdigit():
            out["iso"] = int(iso)
        try:
            out["f_number"] = float(v.get("f-number", "").removeprefix("f/"))
        except ValueError:
            pass
        if v.get("expprogram", "").upper() in EXIF_PROGRAM:
            out["exposure_program"] = EXIF_PROGRAM[v["expprogram"].upper()]
        if v.get("whitebalance"):
            out["white_balance"] = 0 if v["whitebalance"].lower().startswith("auto") else 1
        return out
