"""One camera through libgphoto2 (python-gphoto2, the optional extra ``btfrig[gphoto]``).

`open_camera(model, port)` finds and opens it: with neither, libgphoto2's auto-detection
(the first camera on USB); with a model ("Nikon DSC D750") and a port ("usb:001,004",
"disk:/path"), exactly that one. The "Directory Browse" driver with a ``disk:PATH`` port
serves a folder as a camera; the simulator's card is tested that way (docs/camera.md says
what that route proves and what not).

`GPhoto2Camera` is the camera as plain calls: `config_values` (the configuration tree as
widget name -> value), `free_bytes` (the storage information), `list_files`, `download`
(into a folder atomically, under the camera's name), `new_files` (files the camera has
added since the last call: libgphoto2's events where the driver has them, else a fresh
listing), `trigger` (a host-fired capture over USB). A camera that stopped answering
raises `CameraLost`; `reconnect()` opens it again.

The Directory Browse driver has no configuration tree, and lists only media files (a
JSON file on its card is invisible to it). The simulated camera keeps its menu as
`CONFIG_FILE` (widget name -> value, as libgphoto2 names them for a Nikon) at the root of
the folder the driver serves; `config_values` reads that file beside libgphoto2, from
the ``disk:`` port's folder. Everything else (listing, storage, downloads) goes through
libgphoto2.
"""

from __future__ import annotations

import json
from pathlib import Path

from btfrig.atomic_file import commit_pending, write_pending
from btfrig.errors import BtfrigError

CONFIG_FILE = "btfrig-camera-config.json"
DIRECTORY_MODEL = "Directory Browse"


class CameraError(BtfrigError):
    """The camera refused or could not be opened."""


class CameraLost(CameraError):
    """The camera stopped answering (USB unplugged, camera off, card door opened)."""


def _gp():
    try:
        import gphoto2 as gp
    except ImportError:
        raise CameraError("the camera needs python-gphoto2: pip install 'btfrig[gphoto]'") from None
    return gp


def parse_camera_arg(text: str) -> dict:
    """``gphoto2``, ``gphoto2:MODEL`` or ``gphoto2:MODEL@PORT`` -> {"model", "port"}."""
    kind, _, rest = text.partition(":")
    if kind != "gphoto2":
        raise CameraError(f"--camera {text!r}: say gphoto2, gphoto2:MODEL or gphoto2:MODEL@PORT")
    model, _, port = rest.partition("@")
    return {"model": model.strip() or None, "port": port.strip() or None}


def detect() -> list[tuple[str, str]]:
    """The cameras libgphoto2 finds now, as (model, port)."""
    gp = _gp()
    found = gp.Camera.autodetect()
    return [(found.get_name(i), found.get_value(i)) for i in range(found.count())]


class GPhoto2Camera:
    """See the module docstring."""

    def __init__(self, *, model: str | None = None, port: str | None = None) -> None:
        self.model, self.port = model, port
        self._camera = None
        self._events = True
        self._known: set[tuple[str, str]] = set()
        self.open()

    # ------------------------------------------------------------------ connection
    def open(self) -> None:
        gp = _gp()
        camera = gp.Camera()
        try:
            if self.model or self.port:
                if not (self.model and self.port):
                    for name, where in detect():
                        if (self.model in (None, name)) and (self.port in (None, where)):
                            self.model, self.port = name, where
                            break
                    else:
                        raise CameraError(f"no camera {self.model or ''} {self.port or ''} found by libgphoto2 "
                                          f"(found: {detect() or 'none'})".replace("  ", " "))
                abilities = gp.CameraAbilitiesList()
                abilities.load()
                index = abilities.lookup_model(self.model)
                if index < 0:
                    raise CameraError(f"libgphoto2 has no driver for the model {self.model!r}")
                camera.set_abilities(abilities.get_abilities(index))
                ports = gp.PortInfoList()
                ports.load()
                where = ports.lookup_path(self.port)
                if where < 0:
                    raise CameraError(f"libgphoto2 has no port {self.port!r}")
                camera.set_port_info(ports.get_info(where))
            camera.init()
        except gp.GPhoto2Error as exc:
            raise CameraLost(f"cannot open the camera {self.model or '(auto-detected)'} at "
                             f"{self.port or '(auto)'}: {exc}") from None
        self._camera = camera
        if not self.model:
            self.model = camera.get_abilities().model
        if not self.port:
            self.port = camera.get_port_info().get_path()
        self._events = self.model != DIRECTORY_MODEL

    def close(self) -> None:
        if self._camera is not None:
            try:
                self._camera.exit()
            except Exception:
                pass
            self._camera = None

    def reconnect(self) -> None:
        """Opens the camera again (after `CameraLost`); raises CameraLost while it is away."""
        self.close()
        self.open()

    def _call(self, what: str, fn, *args):
        gp = _gp()
        if self._camera is None:
            raise CameraLost(f"the camera is not connected ({what})")
        try:
            return fn(*args)
        except gp.GPhoto2Error as exc:
            if exc.code in (gp.GP_ERROR_NOT_SUPPORTED,):
                raise
            raise CameraLost(f"the camera stopped answering ({what}): {exc}") from None

    # ------------------------------------------------------------------ settings
    def config_values(self) -> dict[str, str]:
        """The configuration tree as widget name -> value (text); see CONFIG_FILE."""
        gp = _gp()
        try:
            root = self._call("reading its configuration", self._camera.get_config)
        except gp.GPhoto2Error:  # the driver has no configuration tree
            return self._config_file()
        out: dict[str, str] = {}
        stack = [root]
        while stack:
            w = stack.pop()
            for i in range(w.count_children()):
                stack.append(w.get_child(i))
            if w.get_type() in (gp.GP_WIDGET_WINDOW, gp.GP_WIDGET_SECTION, gp.GP_WIDGET_BUTTON):
                continue
            try:
                out[w.get_name()] = str(w.get_value())
            except gp.GPhoto2Error:
                continue
        return out

    def _config_file(self) -> dict[str, str]:
        if self.model != DIRECTORY_MODEL or not (self.port or "").startswith("disk:"):
            return {}
        try:
            data = (Path(self.port.removeprefix("disk:")) / CONFIG_FILE).read_bytes()
        except FileNotFoundError:
            return {}
        except OSError as exc:
            raise CameraLost(f"the card at {self.port} cannot be read: {exc.strerror or exc}") from None
        try:
            values = json.loads(data)
        except ValueError as exc:
            raise CameraError(f"the card's {CONFIG_FILE} is not JSON: {exc}") from None
        return {str(k): str(v) for k, v in values.items()} if isinstance(values, dict) else {}

    def free_bytes(self) -> int | None:
        """Free space on the first card (None where the driver does not report it)."""
        gp = _gp()
        try:
            infos = self._call("reading its storage", self._camera.get_storageinfo)
        except gp.GPhoto2Error:
            return None
        free = [i.freekbytes for i in infos if i.fields & gp.GP_STORAGEINFO_MAXCAPACITY or i.freekbytes]
        return int(free[0]) * 1024 if free else None

    def summary(self) -> dict:
        return {"model": self.model, "port": self.port, "events": self._events}

    # ------------------------------------------------------------------ files
    def list_files(self, folder: str = "/") -> list[tuple[str, str]]:
        """Every file on the camera under `folder`, as (folder, name), depth first."""
        out: list[tuple[str, str]] = []
        self._walk(folder, out)
        return out

    def _walk(self, folder: str, out: list) -> None:
        files = self._call(f"listing {folder}", self._camera.folder_list_files, folder)
        out.extend((folder, files.get_name(i)) for i in range(files.count()))
        subs = self._call(f"listing {folder}", self._camera.folder_list_folders, folder)
        for i in range(subs.count()):
            self._walk(folder.rstrip("/") + "/" + subs.get_name(i), out)

    def file_mtime(self, folder: str, name: str) -> float:
        """When the camera wrote `folder/name` (Unix time; 0 where the driver does not say)."""
        gp = _gp()
        try:
            return float(self._call(f"reading {folder}/{name}", self._camera.file_get_info, folder, name).file.mtime)
        except gp.GPhoto2Error:
            return 0.0

    def _read(self, folder: str, name: str) -> bytes:
        gp = _gp()
        cfile = self._call(f"downloading {folder}/{name}", self._camera.file_get, folder, name, gp.GP_FILE_TYPE_NORMAL)
        return bytes(memoryview(cfile.get_data_and_size()))

    def download(self, folder: str, name: str, into: Path) -> Path:
        """The camera's file `folder/name` into `into/name`, atomically; returns its path."""
        data = self._read(folder, name)
        dest = Path(into) / name
        tmp = write_pending(dest, data)
        commit_pending(tmp, dest)
        return dest

    def mark_known(self, files: list[tuple[str, str]]) -> None:
        self._known.update(files)

    def new_files(self, timeout_ms: int = 200) -> list[tuple[str, str]]:
        """Files the camera added since the last call, oldest first (see the module docstring)."""
        gp = _gp()
        if self._events:
            added = []
            while True:
                kind, data = self._call("waiting for its events", self._camera.wait_for_event, timeout_ms)
                if kind == gp.GP_EVENT_FILE_ADDED:
                    added.append((data.folder, data.name))
                    timeout_ms = 10
                elif kind == gp.GP_EVENT_TIMEOUT:
                    return [f for f in added if f not in self._known and not self._known.add(f)]
        # No events from this driver: list again. libgphoto2 caches a folder's listing
        # until the camera is opened again, so it is opened again (cheap for this driver).
        self.reconnect()
        files = self.list_files("/")
        return [f for f in files if f not in self._known and not self._known.add(f)]

    def trigger(self) -> tuple[str, str]:
        """Fires the shutter from the host over USB; returns the new file (folder, name)."""
        gp = _gp()
        path = self._call("capturing", self._camera.capture, gp.GP_CAPTURE_IMAGE)
        self._known.add((path.folder, path.name))
        return path.folder, path.name


def open_camera(spec: dict | None = None) -> GPhoto2Camera:
    spec = spec or {}
    return GPhoto2Camera(model=spec.get("model"), port=spec.get("port"))
