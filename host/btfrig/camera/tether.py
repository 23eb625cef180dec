"""`TetheredCamera`: a session's frame source that downloads from the camera over libgphoto2.

Every RAW file the camera adds (fired by the IR remote or by the host) is downloaded into
`folder` (the dataset's incoming/ folder) atomically under the camera's own name, then
handed to the engine's frame matching like a watched folder's file. Beyond that:

- a file is taken once: by its place on the card (an event announced twice, the whole
  card listed again after a reconnect, a resumed session finding the card as the run
  before left it: `TAKEN_FILE` in `folder` lists every file taken, written before its
  download) and by its SHA-256 (the same frame under a second name); the second
  arrival is counted in `duplicates`, never reported;
- each frame's EXIF is compared with the first frame's: a change (ISO, shutter,
  aperture, exposure mode, white balance) is a `camera_settings` fault, raised on the
  next poll, after the frame itself was reported (so the engine's ledger stays in
  order) and naming it, so the engine can retake its shot;
- a camera that stops answering raises one `camera_lost` fault; the source then tries
  to open it again every `reconnect_s`, and once it answers lists the card and
  downloads what the camera wrote meanwhile (the IR fires the camera whatever the USB
  cable does). `recovered("camera_lost")` is true from the poll after that backlog was
  reported, so the engine may go on;
- `why_missing()` says what the camera reports when a frame did not come (card full,
  battery, no answer) for the engine's `frame_missing` message.
"""

from __future__ import annotations

import hashlib
import threading
import time
from pathlib import Path

from btfrig.atomic_file import write_atomic
from btfrig.session.faults import SourceFault
from btfrig.session.frames import PARTIAL_SUFFIXES, RAW_SUFFIXES

from .connection import CameraError, CameraLost, GPhoto2Camera
from .settings import TYPICAL_RAW_BYTES, BATTERY_REFUSE_PERCENT, CameraSettings, settings_changed, \
    settings_from_config, settings_from_exif


TAKEN_FILE = ".tethered-files"  # in `folder`: the card's files taken so far, one "folder/name" a line


class TetheredCamera:
    """See the module docstring. `camera` is an open `GPhoto2Camera`."""

    def __init__(self, camera: GPhoto2Camera, folder: str | Path, *, poll_s: float = 0.25,
                 reconnect_s: float = 1.0) -> None:
        self.camera = camera
        self.folder = Path(folder)
        self.poll_s, self.reconnect_s = poll_s, reconnect_s
        self.duplicates = 0
        self.downloaded: list[str] = []
        self._lock = threading.Lock()
        self._taken: set[tuple[str, str]] = set()
        self._hashes: set[str] = set()
        self._baseline: CameraSettings | None = None
        self._baseline_file: str | None = None
        self._pending: SourceFault | None = None
        self._connected = True
        self._lost_reported = False
        self._backlog_delivered = True
        self._next_poll = 0.0
        self._next_reconnect = 0.0

    # ------------------------------------------------------------------ FrameSource
    def start(self, *, newer_than: float | None = None) -> None:
        """What the card holds now is not this session's, except files newer than
        `newer_than` (Unix time; a resumed session's frames written after it stopped)."""
        self.folder.mkdir(parents=True, exist_ok=True)
        files = self._raw_files(self.camera.list_files("/"))
        taken = self._taken_before()
        if newer_than is not None:
            # Written since the first run started and never taken: the run before left them.
            files = [f for f in files if self._mtime(f) < newer_than or f in taken]
        self._taken.update(files)
        self.camera.mark_known(files)
        self._write_taken()

    def poll(self) -> list[Path]:
        now = time.monotonic()
        with self._lock:
            if self._pending is not None:
                fault, self._pending = self._pending, None
                raise fault
            if not self._connected:
                return self._try_reconnect(now)
            # Any poll after the reconnecting one means the engine holds its backlog,
            # whether or not this one is due to ask the camera.
            self._backlog_delivered = True
            if now < self._next_poll:
                return []
            self._next_poll = now + self.poll_s
            try:
                return self._fetch(self.camera.new_files(timeout_ms=50))
            except CameraLost as exc:
                return self._lost(exc, now)

    def forget(self, path: Path) -> None:
        """Names stay taken: a camera's file name is unique on its card."""

    def close(self) -> None:
        self.camera.close()

    # ------------------------------------------------------------------ what the engine asks
    def recovered(self, code: str) -> bool:
        """Whether the fault `code` raised by this source has gone by itself."""
        if code == "camera_lost":
            with self._lock:
                return self._connected and self._backlog_delivered
        return False

    def why_missing(self) -> str:
        """What the camera says about a frame that did not come (one sentence)."""
        with self._lock:
            if not self._connected:
                return "the camera does not answer over USB (turned off, asleep, or its cable is out)"
            try:
                free = self.camera.free_bytes()
                values = self.camera.config_values()
            except (CameraLost, CameraError) as exc:
                return f"the camera does not answer over USB ({exc})"
        if free is not None and free < TYPICAL_RAW_BYTES:
            return f"the camera's card is full ({free / 2**20:.0f} MiB free)"
        battery = settings_from_config(values).battery_percent
        if battery is not None and battery < BATTERY_REFUSE_PERCENT:
            return f"the camera's battery is at {battery} %"
        return ("the camera answers over USB but took no picture: its remote mode has probably timed out "
                "(Custom setting c5, Remote on duration) or the IR receiver does not see the LED; press the "
                "shutter-release half-way, set the release mode to the remote again and resume")

    # ------------------------------------------------------------------ internals
    @staticmethod
    def _raw_files(files: list[tuple[str, str]]) -> list[tuple[str, str]]:
        return [f for f in files if f[1].lower().endswith(RAW_SUFFIXES)
                and not f[1].lower().endswith(PARTIAL_SUFFIXES) and not f[1].startswith(".")]

    def _mtime(self, f: tuple[str, str]) -> float:
        return self.camera.file_mtime(*f)

    def _fetch(self, files: list[tuple[str, str]]) -> list[Path]:
        out = []
        for f in self._raw_files(files):
            if f in self._taken:
                self.duplicates += 1
                continue
            self._taken.add(f)
            self._write_taken()  # before the download: a run dying now never takes it twice
            path = self.camera.download(f[0], f[1], self.folder)
            data = path.read_bytes()
            digest = hashlib.sha256(data).hexdigest()
            if digest in self._hashes:
                self.duplicates += 1
                path.unlink()
                continue
            self._hashes.add(digest)
            self.downloaded.append(f"{f[0].rstrip('/')}/{f[1]}")
            out.append(path)
            self._compare_settings(path.name, data)
        return out

    def _taken_before(self) -> set[tuple[str, str]]:
        try:
            lines = (self.folder / TAKEN_FILE).read_text().splitlines()
        except FileNotFoundError:
            return set()
        return {(line.rsplit("/", 1)[0] or "/", line.rsplit("/", 1)[1]) for line in lines if "/" in line}

    def _write_taken(self) -> None:
        lines = sorted(f"{folder.rstrip('/')}/{name}" for folder, name in self._taken)
        write_atomic(self.folder / TAKEN_FILE, ("\n".join(lines) + "\n").encode())

    def expect(self, settings: CameraSettings) -> None:
        """The settings the camera check read: every frame is compared with them (the
        white balance as fixed or automatic, as EXIF says no more)."""
        wb = settings.white_balance
        self._baseline = CameraSettings(
            source="config", exposure_program=settings.exposure_program, iso=settings.iso,
            shutter_s=settings.shutter_s, aperture_f=settings.aperture_f,
            white_balance=None if wb is None else ("Auto" if wb.lower().startswith("auto") else "Manual"))
        self._baseline_file = "the camera check"

    def _compare_settings(self, name: str, data: bytes) -> None:
        try:
            now = settings_from_exif(data)
        except (ValueError, IndexError, Exception):  # not TIFF-structured: the frame check rejects it
            return
        if self._baseline is None:
            self._baseline, self._baseline_file = now, name
            return
        changes = settings_changed(self._baseline, now)
        if changes:
            message = (f"the camera's settings changed at {name} (against {self._baseline_file}): "
                       + ", ".join(changes))
            if self._pending is not None:
                self._pending.camera_files.append(name)
            else:
                self._pending = SourceFault("camera_settings", message, camera_files=[name])

    def _lost(self, exc: Exception, now: float) -> list[Path]:
        self._connected = False
        self._next_reconnect = now + self.reconnect_s
        if not self._lost_reported:
            self._lost_reported = True
            raise SourceFault("camera_lost", f"the camera stopped answering: {exc}")
        return []

    def _try_reconnect(self, now: float) -> list[Path]:
        if now < self._next_reconnect:
            return []
        self._next_reconnect = now + self.reconnect_s
        try:
            self.camera.reconnect()
            files = self.camera.list_files("/")
        except CameraLost:
            return []
        self._connected, self._lost_reported = True, False
        self._backlog_delivered = False  # true from the next poll on
        self.camera.mark_known(files)
        return self._fetch(files)
