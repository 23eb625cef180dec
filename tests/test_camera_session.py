"""A whole session whose frames come through libgphoto2: `btfrig session run --device sim
--camera gphoto2`. The simulated camera writes its card; libgphoto2's Directory Browse
driver serves it; the host checks the camera, downloads each frame and matches it. The
faults are the camera's own: wrong settings, a setting changed mid-session, remote mode
timed out (no frame after a trigger), the USB cable pulled."""

from __future__ import annotations

import json
import os
import subprocess
import time
from pathlib import Path

import pytest

pytest.importorskip("gphoto2", reason="python-gphoto2 is a dev dependency (pyproject.toml)")

from btfrig.camera.connection import CONFIG_FILE  # noqa: E402
from btfrig.camera.settings import settings_from_exif  # noqa: E402
from btfrig.session import read_journal  # noqa: E402
from btfrig.session.device import CARD_DIR  # noqa: E402
from btfrig.session.device import USB_LINK  # noqa: E402
from tests.sessionrun import btfrig, make_plan, rig_variant, small_scheme  # noqa: E402

FAST = ("--sim-option=--camera-downscale=8", "--darks", "0", "--no-progress")


@pytest.fixture(scope="module")
def plan_file(rig_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    scheme = small_scheme(out, rings=((35.0, 2),))
    return make_plan(rig_path, f"{scheme}:{scheme}", out)[0]  # 4 captures


def run(plan_file: Path, ds: Path, *extra: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", "sim", "--camera", "gphoto2",
                                 "--out", ds, *FAST, *extra), capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL)


def start(plan_file: Path, ds: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(btfrig("session", "run", "--plan", plan_file, "--device", "sim", "--camera", "gphoto2",
                                   "--out", ds, *FAST, *extra), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            stdin=subprocess.DEVNULL, text=True)


def journal(ds: Path) -> list[dict]:
    return read_journal(ds / "journal.jsonl").records if (ds / "journal.jsonl").exists() else []


def wait_for(ds: Path, pred, *, timeout: float = 300) -> list[dict]:
    """Waits on the session's own journal (never a fixed sleep)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        records = journal(ds)
        if pred(records):
            return records
        time.sleep(0.2)
    raise AssertionError(f"the journal never showed it: {[r['type'] for r in journal(ds)]}")


def stored(records: list[dict]) -> list[dict]:
    return [r for r in records if r["type"] == "frame_stored"]


def camera_config(tmp_path: Path, **values: object) -> str:
    path = tmp_path / "camera-config.json"
    path.write_text(json.dumps(values))
    return f"--sim-option=--camera-config={path}"


def test_a_session_runs_end_to_end_with_its_frames_downloaded_through_libgphoto2(plan_file: Path, tmp_path: Path):
    ds = tmp_path / "ds"
    done = run(plan_file, ds)
    assert done.returncode == 0, done.stderr
    records = journal(ds)
    start_rec = next(r for r in records if r["type"] == "start")
    camera = start_rec["device"]["camera"]
    assert camera["kind"] == "gphoto2" and camera["trigger"] == "firmware-ir"
    assert camera["model"] == "Directory Browse" and camera["port"].endswith(USB_LINK)
    assert camera["refused"] is False and camera["settings"]["exposure_program"] == "M"
    frames = stored(records)
    assert len(frames) == 4
    for r in frames:  # the stored frame is the camera's file, byte for byte, under its name
        assert (ds / r["file"]).read_bytes() == (ds / CARD_DIR / r["camera_file"]).read_bytes()
        assert settings_from_exif((ds / r["file"]).read_bytes()).iso == 100
    manifest = (ds / "dataset.yaml").read_text()
    assert "firmware-ir" in manifest and "exposure_program" in manifest  # the settings read, in the manifest


@pytest.mark.parametrize("widget,value,says", [
    ("imagequality", "JPEG Fine", "NEF (RAW)"),
    ("focusmode", "AF-C", "focus-mode selector"),
    ("iso", "Auto", "Auto ISO sensitivity control to OFF"),
])
def test_the_camera_check_refuses_before_the_first_move(plan_file: Path, tmp_path: Path, widget, value, says):
    ds = tmp_path / "ds"
    done = run(plan_file, ds, camera_config(tmp_path, **{widget: value}))
    assert done.returncode == 1
    last = done.stderr.strip().splitlines()[-1]
    assert last.startswith("btfrig session: error: camera check refused") and says in last, done.stderr
    assert not any(r["type"] == "move" for r in journal(ds))  # nothing moved


@pytest.fixture(scope="module")
def one_in_flight_plan(rig_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same plan on a rig whose camera buffers one frame: a shot waits for the one before."""
    out = tmp_path_factory.mktemp("plan1")
    scheme = small_scheme(out, rings=((35.0, 2),))
    return make_plan(rig_variant(rig_path, out, "buffer1", buffer_frames=1), f"{scheme}:{scheme}", out)[0]


def test_no_frame_after_a_trigger_is_retaken_once_then_pauses_with_the_cause(one_in_flight_plan: Path,
                                                                            tmp_path: Path):
    ds = tmp_path / "ds"
    # Remote mode ends after 0.2 s (simulated) without a trigger: the second shot finds it over.
    done = run(one_in_flight_plan, ds, camera_config(tmp_path, remotetimeout="0.2 s"), "--frame-timeout", "3")
    assert done.returncode == 3, done.stderr  # paused, no operator at this terminal: suspended
    records = journal(ds)
    missing = [r for r in records if r["type"] == "frame_missing"]
    by_shot: dict[str, list[int]] = {}
    for m in missing:
        by_shot.setdefault(m["shot"], []).append(m["attempt"])
    assert by_shot["capture:1"] == [1, 2] and all(len(a) <= 2 for a in by_shot.values()), by_shot  # retaken once
    fault = [r for r in records if r["type"] == "fault"][-1]
    assert fault["code"] == "frame_missing" and fault["message"].startswith("capture:1: no frame")
    assert "remote mode has probably timed out" in fault["message"]
    assert "remote mode has probably timed out" in done.stderr
    assert len(stored(records)) == 1


def test_several_frames_in_flight_when_the_camera_stops_pause_with_what_the_camera_says(plan_file: Path,
                                                                                      tmp_path: Path):
    ds = tmp_path / "ds"
    done = run(plan_file, ds, camera_config(tmp_path, remotetimeout="0.2 s"), "--frame-timeout", "3")
    assert done.returncode == 3, done.stderr
    fault = [r for r in journal(ds) if r["type"] == "fault"][-1]
    # Which of the frames in flight is whose cannot be told (docs/sessions.md): the engine's
    # camera_skipped, with the camera's own account of why.
    assert fault["code"] == "camera_skipped" and "remote mode has probably timed out" in fault["message"]


def test_a_setting_changed_mid_session_pauses_and_its_frames_are_retaken(plan_file: Path, tmp_path: Path):
    ds = tmp_path / "ds"
    # After the first shot the technician turns the ISO dial (three shots to come). The
    # simulated body does it itself: the twin's shots follow each other within
    # milliseconds of wall time, too fast for the test to edit the menu between two.
    done = run(plan_file, ds, camera_config(tmp_path, dial_turns={"1": {"iso": "400"}}))
    assert done.returncode == 3, done.stderr
    records = journal(ds)
    fault = [r for r in records if r["type"] == "fault"][-1]
    assert fault["code"] == "camera_settings" and "iso 100 -> 400" in fault["message"]
    invalidated = [r for r in records if r["type"] == "invalidated"]
    assert invalidated and invalidated[0]["reason"] == "camera_settings"
    # resumed: the simulated body starts again set up as before (ISO 100); every stored frame is ISO 100
    done = subprocess.run(btfrig("session", "resume", ds, "--no-progress"), capture_output=True, text=True,
                          timeout=600, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stderr
    records = journal(ds)
    final = {}
    for r in records:
        if r["type"] == "frame_stored":
            final[r["shot"]] = r
        elif r["type"] == "invalidated":
            for shot in r["shots"]:
                final.pop(shot, None)
    assert len([s for s in final if s.startswith("capture")]) == 4
    assert {settings_from_exif((ds / r["file"]).read_bytes()).iso for r in final.values()} == {100}


def test_the_usb_cable_pulled_mid_session_pauses_reconnects_and_goes_on(plan_file: Path, tmp_path: Path):
    ds = tmp_path / "ds"
    proc = start(plan_file, ds)
    try:
        wait_for(ds, lambda rs: len(stored(rs)) >= 1)
        link = ds / USB_LINK
        os.unlink(link)  # unplugged
        wait_for(ds, lambda rs: any(r["type"] == "fault" and r["code"] == "camera_lost" for r in rs))
        os.symlink(CARD_DIR, link, target_is_directory=True)  # plugged in again
        out, err = proc.communicate(timeout=600)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    records = journal(ds)
    kinds = [r["type"] for r in records]
    assert "resumed" in kinds[kinds.index("fault"):]
    frames = stored(records)
    assert len(frames) == 4 and len({r["camera_file"] for r in frames}) == 4  # each taken once
