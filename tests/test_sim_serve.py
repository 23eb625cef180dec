"""`btfrig sim serve`: the serial line comes first, and the camera writes one RAW per shutter."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest
import rawpy

from btfrig.link.riglink import RigLink


def start(args: list[str]) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen([sys.executable, "-m", "btfrig.cli", "sim", "serve", *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    first = proc.stdout.readline()  # type: ignore[union-attr]
    assert first.startswith("serial: /dev/"), (first, proc.stderr.read() if proc.poll() is not None else "")  # type: ignore[union-attr]
    return proc, first.split(": ", 1)[1].strip()


def stop(proc: subprocess.Popen) -> list[dict]:
    proc.terminate()
    out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def test_twin_serve_with_camera_writes_a_raw_per_shutter(tmp_path: Path) -> None:
    proc, port = start(["--twin", "--camera", str(tmp_path / "raw")])
    with RigLink(port) as link:
        # G4: the next move waits for the 0.5 s exposure (docs/firmware-protocol.md)
        for line in ("M355 S1", "G1 X10 A40", "M240 P10", "G4 P500", "G1 Y-5", "M240"):
            assert link.send(line).errors == []
    deadline = time.monotonic() + 60
    while len(list((tmp_path / "raw").glob("DSC_*.dng"))) < 2 and time.monotonic() < deadline:
        time.sleep(0.2)
    events = stop(proc)
    shots = sorted((tmp_path / "raw").glob("DSC_*.dng"))
    assert len(shots) == 2
    assert [e["ev"] for e in events].count("shutter") == 2
    captures = [e for e in events if e["ev"] == "capture"]
    assert len(captures) == 2 and not any(e["moved"] for e in captures)
    with rawpy.imread(str(shots[0])) as raw:
        assert raw.raw_image_visible.size > 0


@pytest.mark.firmware
def test_firmware_serve_prints_serial_first_and_answers(firmware_elf: Path) -> None:
    proc, port = start(["--firmware", str(firmware_elf)])
    with RigLink(port) as link:
        assert link.send("M115").lines[0].startswith("FIRMWARE_NAME:btfrig")
    events = stop(proc)
    assert any(e["ev"] == "reset" and e["cause"] == "dtr" for e in events)


def test_serve_with_a_bad_rig_file_fails_with_one_line(tmp_path: Path) -> None:
    bad = tmp_path / "rig.yaml"
    bad.write_text("name: [unclosed\n")
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "sim", "serve", "--twin", "--rig", str(bad)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.startswith("btfrig sim: error:") and str(bad) in done.stderr


def test_serve_with_a_camera_folder_it_cannot_create_names_the_folder(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder\n")
    camera_dir = blocker / "raw"
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "sim", "serve", "--twin", "--camera", str(camera_dir)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.startswith("btfrig sim: error: camera folder") and str(camera_dir) in done.stderr
    assert "Traceback" not in done.stderr and len(done.stderr.splitlines()) == 1


@pytest.mark.firmware
def test_serve_with_a_file_that_is_not_an_elf_says_so_in_one_line(tmp_path: Path) -> None:
    not_elf = tmp_path / "firmware.hex"
    not_elf.write_text(":00000001FF\n")
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "sim", "serve", "--firmware", str(not_elf)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr == f"btfrig sim: error: firmware ELF {not_elf}: not an ELF file (build one with `make firmware`)\n"


@pytest.mark.firmware
@pytest.mark.parametrize("name", ["passwd", "host-elf"])
def test_serve_refuses_a_file_that_is_not_an_avr_elf_instead_of_serving_a_dead_port(tmp_path: Path, name: str) -> None:
    # /etc/passwd is not an ELF; the Python interpreter is an ELF, but for the host's CPU.
    path = Path("/etc/passwd") if name == "passwd" else Path(os.path.realpath(sys.executable))
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "sim", "serve", "--firmware", str(path)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1 and done.stdout == ""  # no `serial:` line: nothing is served
    assert done.stderr.startswith(f"btfrig sim: error: firmware ELF {path}: ") and len(done.stderr.splitlines()) == 1
    assert ("not an ELF file" if name == "passwd" else "not an AVR") in done.stderr


@pytest.mark.parametrize("speed", ["-1", "nan", "inf"])
def test_serve_refuses_a_twin_speed_that_is_negative_or_not_finite(speed: str) -> None:
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "sim", "serve", "--twin", "--speed", speed],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 1
    assert done.stderr.startswith("btfrig sim: error: --speed must be") and len(done.stderr.splitlines()) == 1


def test_a_frame_the_camera_cannot_write_is_an_event_and_the_camera_carries_on(tmp_path: Path) -> None:
    import shutil
    import threading

    raw_dir = tmp_path / "raw"
    proc, port = start(["--twin", "--camera", str(raw_dir)])
    events: list[dict] = []
    reader = threading.Thread(target=lambda: events.extend(json.loads(line) for line in proc.stdout
                                                           if line.startswith("{")), daemon=True)
    reader.start()

    def wait_for(kind: str, count: int) -> None:
        deadline = time.monotonic() + 60
        while [e["ev"] for e in events].count(kind) < count:
            assert time.monotonic() < deadline, f"no {kind} event: {events[-3:]}"
            time.sleep(0.1)

    with RigLink(port) as link:
        assert link.send("M240").errors == []
        wait_for("capture", 1)
        shutil.rmtree(raw_dir)
        raw_dir.write_text("not a folder")  # like a card that went away: every write fails
        assert link.send("M240").errors == []
        wait_for("camera_error", 1)
        raw_dir.unlink()
        raw_dir.mkdir()
        assert link.send("M240").errors == []
        wait_for("capture", 2)
    proc.terminate()
    assert proc.wait(timeout=30) == 0
    reader.join(timeout=10)
    error = next(e for e in events if e["ev"] == "camera_error")
    assert str(raw_dir) in error["error"]
    assert len(list(raw_dir.glob("DSC_*.dng"))) == 1
