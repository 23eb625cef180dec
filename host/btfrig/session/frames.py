"""Where frames come from, and the checks every frame passes before it is stored.

A `FrameSource` yields the camera's new files in the order they arrive:

- `WatchedFolder`: a folder the camera's files land in (a tethering tool's download
  folder, or the simulator's ``--camera`` folder). Files already there when watching
  starts are not frames of this session; hidden and partial files (``.part``, ``.tmp``)
  are skipped; a file counts once its size has held still for one poll.
- `GPhoto2Source` (optional extra ``btfrig[gphoto]``): a camera on USB through
  libgphoto2, each new file downloaded into a folder as it is announced.

`check_frame` reads a file once: its SHA-256, whether it decodes as a RAW (rawpy, i.e.
LibRaw), its pixel size and its capture time (EXIF DateTimeOriginal + SubSecTimeOriginal
from the TIFF structure that DNG and NEF share; TIFF 6.0 and the Exif 2.3 tag numbers).
"""

from __future__ import annotations

import datetime as dt
import hashlib
import os
import queue
import struct
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

RAW_SUFFIXES = (".dng", ".nef", ".cr2", ".cr3", ".arw", ".raf", ".orf", ".rw2", ".pef")
PARTIAL_SUFFIXES = (".part", ".tmp", ".partial", ".crdownload")


class FrameSource(Protocol):
    """The camera side of a session (see the module docstring)."""

    folder: Path

    def start(self, *, newer_than: float | None = None) -> None:
        """Begin: from now on, new files (and those modified since `newer_than`) are reported."""

    def poll(self) -> list[Path]:
        """Files completed since the last poll, oldest first. Never blocks for long."""

    def forget(self, path: Path) -> None:
        """The file left the folder (moved into the dataset): its name may come again."""

    def close(self) -> None:
        """Stop watching (idempotent)."""


class WatchedFolder:
    """New RAW files in `folder`, in order of arrival (modification time, then name)."""

    def __init__(self, folder: str | Path, *, suffixes: tuple[str, ...] = RAW_SUFFIXES) -> None:
        self.folder = Path(folder)
        self.suffixes = tuple(s.lower() for s in suffixes)
        self._seen: set[str] = set()
        self._growing: dict[str, tuple[int, int]] = {}

    def start(self, *, newer_than: float | None = None) -> None:
        """Files already there are not reported, except those modified at or after
        `newer_than` (Unix time): a resumed session's frames that came after it stopped."""
        self.folder.mkdir(parents=True, exist_ok=True)
        self._seen = {e.name for e in self._scan()
                      if newer_than is None or e.stat().st_mtime < newer_than}
        self._growing = {}

    def existing(self) -> list[Path]:
        """The files present now (e.g. left over from a crash), oldest first."""
        return [Path(e.path) for e in sorted(self._scan(), key=_arrival_key)]

    def _scan(self) -> list[os.DirEntry]:
        try:
            entries = list(os.scandir(self.folder))
        except FileNotFoundError:
            return []
        return [e for e in entries if not e.name.startswith(".") and e.name.lower().endswith(self.suffixes)
                and not e.name.lower().endswith(PARTIAL_SUFFIXES) and e.is_file()]

    def poll(self) -> list[Path]:
        done = []
        for entry in sorted(self._scan(), key=_arrival_key):
            if entry.name in self._seen:
                continue
            try:
                st = entry.stat()
            except FileNotFoundError:  # it left the folder after the scan (stored by the engine meanwhile)
                self._growing.pop(entry.name, None)
                continue
            sig = (st.st_size, st.st_mtime_ns)
            if st.st_size > 0 and self._growing.get(entry.name) == sig:
                self._seen.add(entry.name)
                del self._growing[entry.name]
                done.append(Path(entry.path))
            else:
                self._growing[entry.name] = sig  # wait one poll: a file written in place may still grow
        return done

    def forget(self, path: Path) -> None:
        """The file left the folder (moved into the dataset): its name may come again."""
        self._seen.discard(path.name)

    def close(self) -> None:
        pass


def _arrival_key(entry: os.DirEntry) -> tuple[int, str]:
    try:
        return (entry.stat().st_mtime_ns, entry.name)
    except FileNotFoundError:
        return (0, entry.name)


class GPhoto2Source:
    """A USB camera through libgphoto2 (python-gphoto2): files the camera announces
    (GP_EVENT_FILE_ADDED, as after a shutter fired by the IR remote) are downloaded
    into `folder`, then reported like a watched folder's."""

    def __init__(self, folder: str | Path) -> None:
        try:
            import gphoto2  # noqa: F401  (optional extra)
        except ImportError:
            raise ImportError("the gphoto2 frame source needs python-gphoto2: pip install 'btfrig[gphoto]'") from None
        self.folder = Path(folder)
        self._camera = None
        self._files: "queue.Queue[Path]" = queue.Queue()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start(self, *, newer_than: float | None = None) -> None:
        import gphoto2 as gp

        self.folder.mkdir(parents=True, exist_ok=True)
        self._camera = gp.Camera()
        self._camera.init()
        self._thread = threading.Thread(target=self._listen, name="gphoto2", daemon=True)
        self._thread.start()

    def _listen(self) -> None:
        import gphoto2 as gp

        while not self._stop.is_set():
            kind, data = self._camera.wait_for_event(200)
            if kind == gp.GP_EVENT_FILE_ADDED:
                src = self._camera.file_get(data.folder, data.name, gp.GP_FILE_TYPE_NORMAL)
                dest = self.folder / data.name
                tmp = dest.with_name(dest.name + ".part")
                src.save(str(tmp))
                os.replace(tmp, dest)
                self._files.put(dest)

    def poll(self) -> list[Path]:
        out = []
        while True:
            try:
                out.append(self._files.get_nowait())
            except queue.Empty:
                return out

    def forget(self, path: Path) -> None:
        pass

    def close(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5)
        if self._camera is not None:
            self._camera.exit()
            self._camera = None


# --- checking one frame ---------------------------------------------------------------


@dataclass(frozen=True)
class FrameCheck:
    path: Path
    size: int
    sha256: str
    decodes: bool
    error: str | None  # why it does not decode
    width: int | None
    height: int | None
    capture_time: str | None  # ISO 8601 from EXIF (camera clock), None if absent
    capture_ts: float | None  # the same as seconds (camera clock read as UTC), for ordering
    arrived: float  # host wall clock when the file was complete


def check_frame(path: str | Path) -> FrameCheck:
    """Hash, decode and date one RAW file (see the module docstring)."""
    import rawpy  # heavy; only when frames are checked

    path = Path(path)
    data = path.read_bytes()
    digest = hashlib.sha256(data).hexdigest()
    decodes, error, width, height = True, None, None, None
    try:
        with rawpy.imread(str(path)) as raw:
            h, w = raw.raw_image_visible.shape
            width, height = int(w), int(h)
            if width <= 0 or height <= 0:
                raise ValueError("no pixels")
    except Exception as exc:  # LibRawError and its kin: the file is not a usable RAW
        decodes, error = False, f"{type(exc).__name__}: {exc}".strip()
    stamp = None
    try:
        stamp = exif_capture_time(data)
    except (ValueError, struct.error):
        stamp = None
    iso = stamp.isoformat() if stamp else None
    ts = stamp.replace(tzinfo=dt.timezone.utc).timestamp() if stamp else None
    return FrameCheck(path, len(data), digest, decodes, error, width, height, iso, ts, time.time())


_DATETIME_ORIGINAL, _SUBSEC_ORIGINAL, _DATETIME, _EXIF_IFD = 0x9003, 0x9291, 0x0132, 0x8769


def exif_capture_time(data: bytes) -> dt.datetime | None:
    """DateTimeOriginal (+ SubSecTimeOriginal) of a TIFF-structured RAW, else DateTime."""
    if data[:2] == b"II":
        end = "<"
    elif data[:2] == b"MM":
        end = ">"
    else:
        raise ValueError("not a TIFF-structured file")
    (ifd0,) = struct.unpack_from(end + "I", data, 4)
    tags = _ifd_ascii(data, end, ifd0)
    exif_ptr = tags.pop("_exif", None)
    if exif_ptr is not None:
        tags.update({k: v for k, v in _ifd_ascii(data, end, exif_ptr).items() if k != "_exif"})
    text = tags.get(_DATETIME_ORIGINAL) or tags.get(_DATETIME)
    if not text:
        return None
    stamp = dt.datetime.strptime(text.strip(), "%Y:%m:%d %H:%M:%S")
    sub = (tags.get(_SUBSEC_ORIGINAL) or "").strip()
    if sub.isdigit():
        stamp += dt.timedelta(seconds=int(sub) / 10 ** len(sub))
    return stamp


def _ifd_ascii(data: bytes, end: str, offset: int) -> dict:
    (count,) = struct.unpack_from(end + "H", data, offset)
    out: dict = {}
    for i in range(count):
        tag, typ, n, value = struct.unpack_from(end + "HHII", data, offset + 2 + 12 * i)
        if tag == _EXIF_IFD and typ in (4, 13):
            out["_exif"] = value
        elif tag in (_DATETIME_ORIGINAL, _SUBSEC_ORIGINAL, _DATETIME) and typ == 2:
            raw = data[offset + 2 + 12 * i + 8: offset + 2 + 12 * i + 8 + n] if n <= 4 else data[value:value + n]
            out[tag] = raw.rstrip(b"\x00").decode("ascii", "replace")
    return out
