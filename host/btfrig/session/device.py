"""The device a session runs on: a serial port, or a simulated rig the runner starts.

``--device PORT`` is a board on a serial port (``/dev/ttyACM0``, a pty); its camera's
files arrive in the folder given by ``--frames``, or are downloaded from the camera
through libgphoto2 with ``--camera gphoto2[:MODEL[@PORT]]`` (btfrig.camera). With
``--device sim --camera gphoto2`` the simulated camera writes to a card folder
(`CARD_DIR` in the dataset) that libgphoto2's Directory Browse driver serves. ``--device sim`` starts ``btfrig sim
serve`` (the twin, or with ``--firmware ELF`` the firmware in simavr) with the dataset's
rig file and its synthetic camera writing into the dataset's incoming/ folder, and stops
it when the session ends (or when the runner dies: the simulator is told to stop with
the runner, so a killed session leaves no simulator behind).

The host package never imports the simulator: the simulator is another process, reached
through its command line and its pty, as a real rig is.
"""

from __future__ import annotations

import ctypes
import json
import signal
import subprocess
import sys
import threading
from collections import deque
from pathlib import Path

from btfrig.camera.connection import DIRECTORY_MODEL, parse_camera_arg
from btfrig.errors import BtfrigError
from btfrig.link.riglink import RigLink

CARD_DIR = ".camera-card"  # in a simulated session's dataset: the simulated camera's card
# ... and the simulated USB cable: a symbolic link to the card, the folder libgphoto2's
# Directory Browse driver serves (`disk:` port). Removing it unplugs the camera from the
# host while the camera itself still writes its card, as a real one does.
USB_LINK = ".camera-usb"


class DeviceError(BtfrigError):
    """The device could not be reached or started."""


def device_spec(device: str, *, firmware: str | Path | None = None, frames: str | Path | None = None,
                camera: str | None = None) -> dict:
    """What the dataset remembers about its device (JSON-able). `camera`:
    ``gphoto2[:MODEL[@PORT]]``, the camera through libgphoto2 (fired by the IR shutter)."""
    if device == "sim":
        spec: dict = {"kind": "sim", "firmware": str(Path(firmware).resolve()) if firmware else None}
    else:
        if firmware:
            raise DeviceError("--firmware goes with --device sim (a real board runs the firmware it was flashed with)")
        spec = {"kind": "port", "port": device}
    if camera is not None:
        if frames is not None:
            raise DeviceError("--camera and --frames are two ways to get the frames: give one")
        spec["camera"] = {"kind": "gphoto2", **parse_camera_arg(camera), "trigger": "firmware-ir"}
    if frames is not None:
        spec["frames"] = str(Path(frames).resolve())
    elif spec["kind"] == "port" and camera is None:
        raise DeviceError(f"--device {device}: say where the camera's files arrive with --frames DIR, "
                          "or take them from the camera with --camera gphoto2")
    return spec


def sim_card_camera(spec: dict, card: Path) -> dict:
    """A simulated rig's camera: its card served by libgphoto2's Directory Browse driver,
    through the USB_LINK beside it."""
    card = Path(card).resolve()
    card.mkdir(parents=True, exist_ok=True)
    link = card.parent / USB_LINK
    if not link.is_symlink():
        link.symlink_to(card.name, target_is_directory=True)
    return {**spec["camera"], "model": DIRECTORY_MODEL, "port": f"disk:{link}"}


class PortDevice:
    def __init__(self, spec: dict) -> None:
        self.spec = spec
        self.frames_dir = Path(spec["frames"]) if spec.get("frames") else None  # None: a camera (spec["camera"])

    def connect(self) -> RigLink:
        return RigLink(self.spec["port"]).connect()

    def close(self) -> None:
        pass


def _die_with_parent() -> None:  # pragma: no cover - runs in the child before exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class SimDevice:
    """`btfrig sim serve` in a child process, its camera writing into `frames_dir`."""

    def __init__(self, spec: dict, *, rig_file: Path, frames_dir: Path, extra_args: list[str] | None = None,
                 camera: bool = True, control: bool = False) -> None:
        self.spec = spec
        self.frames_dir = Path(spec.get("frames") or frames_dir)
        which = ["--firmware", spec["firmware"]] if spec.get("firmware") else ["--twin"]
        # Without a camera (`btfrig rig` by hand) the simulator starts much faster.
        argv = [sys.executable, "-m", "btfrig.cli", "sim", "serve", *which, "--rig", str(rig_file),
                *(["--camera", str(self.frames_dir)] if camera else []), *(["--control"] if control else []),
                *(extra_args or [])]
        self._acks: deque[dict] = deque(maxlen=50)
        self._ack_ready = threading.Condition()
        self._control_lock = threading.Lock()
        # With `control`, the simulator's control channel (its stdin) is a pipe of ours:
        # `control()` switches what its camera renders (a calibration's target).
        self._proc = subprocess.Popen(argv, stdin=subprocess.PIPE if control else None,
                                      stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                      preexec_fn=_die_with_parent)
        first = self._proc.stdout.readline().strip()  # type: ignore[union-attr]
        if not first.startswith("serial: "):
            self._proc.kill()
            err = self._proc.communicate()[1].strip().splitlines()
            raise DeviceError(f"the simulator did not start: {err[-1] if err else first or 'no output'}")
        self.port = first.removeprefix("serial: ")
        # The event stream must be read, or the simulator blocks on a full pipe.
        self._reader = threading.Thread(target=self._drain, name="sim-events", daemon=True)
        self._reader.start()

    def _drain(self) -> None:
        # The simulator reports every rig event here (moves, exposure samples, card
        # writes): thousands a session. Only the control channel's acks concern the host,
        # and parsing the rest cost the runner's process several ms per capture.
        for line in self._proc.stdout:  # type: ignore[union-attr]
            if line.startswith("{") and '"ack"' in line:
                try:
                    ev = json.loads(line)
                except ValueError:
                    continue
                if ev.get("ev") == "ack":
                    with self._ack_ready:
                        self._acks.append(ev)
                        self._ack_ready.notify_all()

    def control(self, line: str, *, timeout_s: float = 30.0) -> dict:
        """Sends one control command (docs/simulator.md) and returns its `ack` event;
        DeviceError when the simulator refuses it or does not answer."""
        if self._proc.stdin is None:
            raise DeviceError("this simulator was started without its control channel")
        command = " ".join(line.split())
        with self._control_lock:
            with self._ack_ready:
                self._acks.clear()
            try:
                self._proc.stdin.write(command + "\n")
                self._proc.stdin.flush()
            except (BrokenPipeError, ValueError):
                raise DeviceError(f"the simulator has exited (code {self._proc.poll()})") from None
            with self._ack_ready:
                if not self._ack_ready.wait_for(lambda: any(a.get("command") == command for a in self._acks), timeout_s):
                    raise DeviceError(f"the simulator did not acknowledge {command!r} within {timeout_s:.0f} s")
                ack = next(a for a in self._acks if a.get("command") == command)
        if not ack.get("ok"):
            raise DeviceError(ack.get("error") or f"the simulator refused {command!r}")
        return ack

    def connect(self) -> RigLink:
        if self._proc.poll() is not None:
            raise DeviceError(f"the simulator has exited (code {self._proc.returncode})")
        return RigLink(self.port).connect()

    def close(self) -> None:
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
