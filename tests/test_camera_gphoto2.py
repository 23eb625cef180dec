"""The camera module against libgphoto2 itself (python-gphoto2's wheel: the library and
its drivers), through the Directory Browse driver serving a folder as the camera's card.

What this route proves and what not is in docs/camera.md ("How it is tested").
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import numpy as np
import pytest

gp = pytest.importorskip("gphoto2", reason="python-gphoto2 is a dev dependency (pyproject.toml)")

from btfrig.camera import CONFIG_FILE, Expected, camera_check, open_camera, settings_from_exif  # noqa: E402
from btfrig.camera.tether import TetheredCamera  # noqa: E402
from btfrig.rig import load_rig  # noqa: E402
from btfrig.session.faults import SourceFault  # noqa: E402
from btfrig_sim.camera.colour import CameraColour  # noqa: E402
from btfrig_sim.camera.dng import encode_dng  # noqa: E402
from btfrig_sim.camera_menu import CameraMenu, default_config  # noqa: E402

RIG = load_rig()


def dng_bytes(seed: int, *, iso: int = 100, f_number: float = 8.0, program: int = 1, wb: int = 1) -> bytes:
    raw = np.random.default_rng(seed).integers(600, 4000, size=(16, 24), dtype=np.uint16)
    return encode_dng(raw, black_level=512, white_level=16383, exposure_s=0.5, sim_time_s=10.0 + seed,
                      model="synthetic Nikon D750", colour=CameraColour(), focal_length_mm=105,
                      description={"seed": seed},
                      settings={"iso": iso, "f_number": f_number, "exposure_program": program, "white_balance": wb})


def write_frame(card, name: str, data: bytes) -> None:
    tmp = card / f".{name}.part"
    tmp.write_bytes(data)
    os.replace(tmp, card / name)


def directory_camera(card):
    return open_camera({"model": "Directory Browse", "port": f"disk:{card}"})


def poll_until(source: TetheredCamera, want: int, *, tries: int = 400) -> list:
    """Polls until `want` files came (the source's own rate limit paces it)."""
    got = []
    for _ in range(tries):
        got += source.poll()
        if len(got) >= want:
            return got
        source._next_poll = 0.0  # noqa: SLF001 - do not wait out the rate limit in a test
    return got


def test_exif_of_a_synthetic_frame_carries_the_menu_settings():
    s = settings_from_exif(dng_bytes(1, iso=400, f_number=5.6, program=3, wb=0))
    assert (s.iso, s.aperture_f, s.exposure_program, s.white_balance, s.shutter_s) == (400, 5.6, "A", "Auto", 0.5)


def test_tethered_download_takes_each_frame_once_under_the_cameras_name(tmp_path):
    card, incoming = tmp_path / "card", tmp_path / "incoming"
    card.mkdir()
    write_frame(card, "DSC_0001.dng", dng_bytes(1))  # on the card before the session: not its frame
    source = TetheredCamera(directory_camera(card), incoming)
    source.start()
    write_frame(card, "DSC_0002.dng", dng_bytes(2))
    got = poll_until(source, 1)
    assert [p.name for p in got] == ["DSC_0002.dng"]
    assert got[0].read_bytes() == (card / "DSC_0002.dng").read_bytes()
    # listed again (every poll of this driver lists the whole card): not taken again
    source._next_poll = 0.0
    assert source.poll() == []
    # the same frame a second time under another name: taken once
    shutil.copy(card / "DSC_0002.dng", card / "DSC_0002_copy.dng")
    write_frame(card, "DSC_0003.dng", dng_bytes(3))
    got = poll_until(source, 1)
    assert [p.name for p in got] == ["DSC_0003.dng"]
    assert source.duplicates == 1 and not (incoming / "DSC_0002_copy.dng").exists()
    assert sorted(p.name for p in incoming.iterdir() if not p.name.startswith(".")) == ["DSC_0002.dng", "DSC_0003.dng"]
    source.close()


def test_a_setting_changed_between_frames_is_a_fault_naming_the_frame(tmp_path):
    card = tmp_path / "card"
    card.mkdir()
    source = TetheredCamera(directory_camera(card), tmp_path / "incoming")
    source.start()
    write_frame(card, "DSC_0001.dng", dng_bytes(1))
    write_frame(card, "DSC_0002.dng", dng_bytes(2, iso=400))
    got = poll_until(source, 2)
    assert [p.name for p in got] == ["DSC_0001.dng", "DSC_0002.dng"]  # reported: the ledger stays in order
    with pytest.raises(SourceFault) as caught:
        source.poll()
    assert caught.value.code == "camera_settings"
    assert caught.value.camera_files == ["DSC_0002.dng"]
    assert "iso 100 -> 400" in str(caught.value)
    source.close()


def test_a_lost_camera_is_one_fault_then_it_reconnects_and_downloads_what_came_meanwhile(tmp_path):
    card, away = tmp_path / "card", tmp_path / "unplugged"
    card.mkdir()
    source = TetheredCamera(directory_camera(card), tmp_path / "incoming", reconnect_s=0.0)
    source.start()
    write_frame(card, "DSC_0001.dng", dng_bytes(1))
    assert [p.name for p in poll_until(source, 1)] == ["DSC_0001.dng"]
    card.rename(away)  # the cable is out: the driver's port is gone
    source._next_poll = 0.0
    with pytest.raises(SourceFault) as caught:
        source.poll()
    assert caught.value.code == "camera_lost"
    assert source.poll() == [] and not source.recovered("camera_lost")  # one fault, not one per poll
    assert "does not answer" in source.why_missing()
    write_frame(away, "DSC_0002.dng", dng_bytes(2))  # the IR still fires the camera
    away.rename(card)
    got = poll_until(source, 1)
    assert [p.name for p in got] == ["DSC_0002.dng"]  # DSC_0001 listed again, taken once
    assert not source.recovered("camera_lost")  # the backlog is with the engine from the next poll on
    source.poll()
    assert source.recovered("camera_lost")
    source.close()


GOOD = default_config(RIG)
WRONG_ONE_AT_A_TIME = [
    ("expprogram", "A", "exposure_program", "turn the mode dial to M"),
    ("imagequality", "JPEG Fine", "image_quality", "NEF (RAW)"),
    ("iso", "Auto", "iso", "Auto ISO sensitivity control to OFF"),
    ("autoiso", "On", "iso", "Auto ISO sensitivity control to OFF"),
    ("iso", "400", "iso", "ISO is 400, the rig file says 100"),
    ("shutterspeed", "1/250", "shutter", "shutter speed is 1/250 s"),
    ("f-number", "f/4", "aperture", "aperture is f/4, the rig file says f/8"),
    ("whitebalance", "Auto", "white_balance", "White balance to a fixed"),
    ("focusmode", "AF-S", "focus_mode", "focus-mode selector"),
    ("batterylevel", "10%", "battery", "battery at 10 %"),
]


@pytest.mark.parametrize("widget,value,key,says", WRONG_ONE_AT_A_TIME, ids=[f"{w}={v}" for w, v, *_ in WRONG_ONE_AT_A_TIME])
def test_the_camera_check_refuses_each_wrong_setting_alone(tmp_path, widget, value, key, says):
    card = tmp_path / "card"
    CameraMenu(RIG, card, overrides={widget: value})  # the simulated body's menu, on its card
    camera = directory_camera(card)
    want = Expected(shutter_s=RIG.camera.exposure_s, frames=3, iso=100, aperture_f=8.0)
    settings, items = camera_check(camera, want)
    refused = [i for i in items if i.level == "refuse"]
    assert [i.key for i in refused] == [key], refused
    assert says in refused[0].message
    # the driver's storage information is the card's file system (others write to it meanwhile)
    assert abs(settings.free_bytes - shutil.disk_usage(card).free) < 256 * 2**20
    camera.close()


def test_the_camera_check_passes_a_camera_set_up_for_the_rig_and_refuses_a_small_card(tmp_path):
    card = tmp_path / "card"
    CameraMenu(RIG, card)
    assert json.loads((card / CONFIG_FILE).read_text()) == GOOD
    camera = directory_camera(card)
    settings, items = camera_check(camera, Expected(shutter_s=RIG.camera.exposure_s, frames=3, iso=100, aperture_f=8.0))
    assert [i for i in items if i.level != "ok"] == []
    assert settings.raw["expprogram"] == "M" and settings.remote_timeout_s == 900
    free_frames = shutil.disk_usage(card).free // (30 * 2**20)
    _, items = camera_check(camera, Expected(shutter_s=RIG.camera.exposure_s, frames=int(free_frames) + 10))
    assert [i.key for i in items if i.level == "refuse"] == ["card"]
    camera.close()


def camera_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "btfrig.cli", "camera", *args], capture_output=True, text=True,
                          timeout=120)


def test_btfrig_camera_status_config_and_capture_at_the_bench(tmp_path):
    card = tmp_path / "card"
    CameraMenu(RIG, card, overrides={"imagequality": "JPEG Fine"})
    which = f"gphoto2:Directory Browse@disk:{card}"
    status = camera_cli("status", "--camera", which)
    assert status.returncode == 2, status.stderr  # refused
    assert "REFUSE image quality is JPEG Fine" in status.stdout and "camera check: REFUSED" in status.stdout
    report = json.loads(camera_cli("status", "--camera", which, "--json").stdout)
    assert report["refused"] and report["settings"]["image_quality"] == "JPEG Fine"
    config = camera_cli("config", "--camera", which)
    assert config.returncode == 0 and "iso = 100" in config.stdout.splitlines()
    capture = camera_cli("capture", "--camera", which, "--out", str(tmp_path))
    assert capture.returncode == 1 and len(capture.stderr.strip().splitlines()) == 1
    assert "cannot be fired from the host over USB" in capture.stderr


def test_no_camera_on_usb_is_one_line_naming_what_was_looked_for(tmp_path):
    missing = camera_cli("status", "--camera", "gphoto2:Nikon DSC D750")
    assert missing.returncode == 1 and len(missing.stderr.strip().splitlines()) == 1
    assert missing.stderr.startswith("btfrig camera: error: no camera Nikon DSC D750")
    bad = camera_cli("status", "--camera", "canon")
    assert bad.returncode == 1 and "say gphoto2, gphoto2:MODEL or gphoto2:MODEL@PORT" in bad.stderr


def test_the_check_reads_a_ptp_camera_through_the_configuration_tree(tmp_path):
    """libgphoto2's virtual PTP camera (the wheel's vusb, which python-gphoto2 loads when
    VCAMERADIR is set): auto-detected as a Nikon D750 by the ptp2 driver, its
    configuration tree read widget by widget, as a real body's is. It reports battery,
    F-number and exposure time; what it does not report is refused, never guessed."""
    env = {**os.environ, "VCAMERADIR": str(tmp_path)}
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "camera", "status", "--json"], capture_output=True,
                          text=True, timeout=120, env=env)
    assert done.returncode == 2, done.stderr
    report = json.loads(done.stdout)
    assert report["model"] == "Nikon DSC D750" and report["port"].startswith("usb:")
    s = report["settings"]
    assert (s["battery_percent"], s["aperture_f"], s["shutter_s"]) == (50, 2.8, 0.01)
    assert s["raw"] == {"batterylevel": "50%", "f-number": "f/2.8", "shutterspeed": "0.0100s"}
    levels = {i["key"]: (i["level"], i["message"]) for i in report["check"]}
    assert levels["iso"] == ("refuse", "ISO: the camera does not report it; set a fixed ISO (Shooting menu > "
                                       "ISO sensitivity settings)")
    assert levels["shutter"][0] == "refuse" and "1/100 s" in levels["shutter"][1]
    assert levels["battery"] == ("ok", "battery 50 %")
