"""The camera's timing in the simulators (docs/simulator.md, "The camera body"): the
exposure window, blur when the rig moves during it, a trigger while the shutter is open,
a full buffer, and files that appear when the card has written them. Each scenario runs
through `btfrig sim serve --camera` on the twin and on the firmware ELF in simavr."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rawpy

from btfrig.rig import load_rig
from btfrig.link.riglink import RigLink
from btfrig_sim.camera import SyntheticCamera, read_capture_info

# Long enough that the host's latency between lines (simavr's clock runs on meanwhile,
# more so on a loaded machine) cannot change what happens: a second trigger is still
# inside the exposure, and the buffer is still full when the fourth comes.
EXPOSURE_S = 1.0
WRITE_S = 4.0
BUFFER = 2


def small_buffer_rig(tmp_path: Path, rig_path: Path) -> Path:
    text = rig_path.read_text()
    assert "buffer_frames: 15" in text and "write_s: 1.5" in text and "exposure_s: 0.5" in text
    out = tmp_path / "rig.yaml"
    out.write_text(text.replace("buffer_frames: 15", f"buffer_frames: {BUFFER}")
                   .replace("write_s: 1.5", f"write_s: {WRITE_S}").replace("exposure_s: 0.5", f"exposure_s: {EXPOSURE_S}"))
    return out


def serve(args: list[str]) -> tuple[subprocess.Popen, str, list[dict], threading.Thread]:
    proc = subprocess.Popen([sys.executable, "-m", "btfrig.cli", "sim", "serve", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, stdin=subprocess.DEVNULL, text=True, bufsize=1)
    first = proc.stdout.readline()  # type: ignore[union-attr]
    assert first.startswith("serial: "), (first, proc.stderr.read())  # type: ignore[union-attr]
    events: list[dict] = []
    reader = threading.Thread(target=lambda: events.extend(json.loads(line) for line in proc.stdout  # type: ignore[union-attr]
                                                           if line.startswith("{")), daemon=True)
    reader.start()
    return proc, first.split(": ", 1)[1].strip(), events, reader


@pytest.mark.parametrize("side", ["twin", pytest.param("firmware", marks=pytest.mark.firmware)])
def test_exposure_blur_busy_buffer_and_card_writes(side: str, tmp_path: Path, rig_path: Path, firmware_elf: Path) -> None:
    rig = small_buffer_rig(tmp_path, rig_path)
    raw_dir = tmp_path / "raw"
    which = ["--twin"] if side == "twin" else ["--firmware", str(firmware_elf)]
    proc, port, events, reader = serve([*which, "--rig", str(rig), "--camera", str(raw_dir)])
    try:
        with RigLink(port) as link:
            for line in ("M355 S1",
                         "M240",          # frame 1 ...
                         "G1 Y-10",       # ... during which the sample turns: blurred
                         f"G4 P{EXPOSURE_S * 1000:.0f}",  # (G4 does not wait for the move)
                         "M240",          # frame 2 (the buffer holds 1 of 2)
                         "M240",          # 0.14 s later: frame 2's shutter is still open
                         f"G4 P{EXPOSURE_S * 1000 + 100:.0f}",
                         "M240",          # frames 1 and 2 wait for the card: the buffer is full
                         f"G4 P{WRITE_S * 1000:.0f}",  # frame 1 reaches the card
                         "M240",          # frame 3
                         f"G4 P{2 * WRITE_S * 1000:.0f}"):  # frames 2 and 3 reach the card
                assert link.send(line).errors == [], line
        deadline = time.monotonic() + 180
        while sum(e["ev"] == "capture" for e in events) < 3:
            assert time.monotonic() < deadline, f"three frames never arrived: {events[-4:]}"
            time.sleep(0.1)
    finally:
        proc.terminate()
        assert proc.wait(timeout=60) == 0, proc.stderr.read()  # type: ignore[union-attr]
        reader.join(timeout=10)
    kinds = [e["ev"] for e in events if e["ev"] in ("shutter", "camera_busy", "camera_buffer_full")]
    assert kinds == ["shutter", "shutter", "shutter", "camera_busy", "shutter", "camera_buffer_full", "shutter"]
    full = next(e for e in events if e["ev"] == "camera_buffer_full")
    assert (full["buffered"], full["capacity"]) == (BUFFER, BUFFER)
    ends = {e["frame"]: e for e in events if e["ev"] == "exposure" and e["k"] == e["of"] - 1}
    starts = {e["frame"]: e for e in events if e["ev"] == "exposure" and e["k"] == 0}
    assert sorted(ends) == [1, 2, 3]
    exposure = load_rig(rig).camera.exposure_s
    for f in ends:  # the window is exposure_s long and opens when the camera decodes the frame
        assert ends[f]["t"] - starts[f]["t"] == pytest.approx(exposure, abs=0.001)
    shutters = [e for e in events if e["ev"] == "shutter"]
    assert starts[1]["t"] == pytest.approx(shutters[0]["t"], abs=0.001)
    assert ends[1]["steps_during"]["Y"] > 0 and not any(ends[2]["steps_during"].values())
    # card writes: one after another, each WRITE_S, from the end of its exposure at the earliest
    captures = {e["frame"]: e for e in events if e["ev"] == "capture"}
    written = {e["frame"]: e["t"] for e in events if e["ev"] == "frame_written"}
    assert written[1] == pytest.approx(ends[1]["t"] + WRITE_S, abs=0.001)
    assert written[2] == pytest.approx(written[1] + WRITE_S, abs=0.001)  # queued behind frame 1
    assert written[3] == pytest.approx(written[2] + WRITE_S, abs=0.001)
    for f, cap in captures.items():
        assert cap["t"] == written[f]  # the file appears with the card's write, not before
    files = sorted(raw_dir.glob("DSC_*.dng"))
    assert [p.name for p in files] == ["DSC_0001.dng", "DSC_0002.dng", "DSC_0003.dng"]
    assert not list(raw_dir.glob(".*.part"))
    meta = [read_capture_info(p)["simulation"] for p in files]
    assert meta[0]["moved"] and meta[0]["joint_range_deg"]["S2"] > 1.0 and meta[0]["blur_deg"] > 1.0
    assert meta[0]["joint_range_deg"]["S1"] == 0 and meta[0]["steps_during"]["Y"] > 0
    assert not meta[1]["moved"] and meta[1]["blur_deg"] == 0 and not meta[2]["moved"]
    # the whole turn, 0 to -10 degrees (-89 steps), happened while the shutter was open
    assert meta[0]["joint_deg"]["S2"] == 0 and meta[0]["joint_deg_end"]["S2"] == pytest.approx(-10, abs=0.06)
    assert meta[0]["joint_range_deg"]["S2"] == pytest.approx(10, abs=0.06)


def test_a_frame_taken_while_the_sample_turns_is_blurred(tmp_path: Path, rig_path: Path) -> None:
    rig = load_rig(rig_path)
    cam = SyntheticCamera(rig, tmp_path, seed=3)
    still = {"S1": 0.0, "S2": 0.0, "S3": 0.0, "S4": 40.0}
    turning = [({**still, "S3": 0.5 * k}, True) for k in range(9)]  # 4 degrees about the sample's normal
    sharp = cam.capture_window("sample", [(still, True)] * 9, 1.0)
    blurred = cam.capture_window("sample", turning, 2.0, steps_during={"X": 0, "Y": 0, "Z": 36, "A": 0})

    def detail(path: Path) -> float:
        with rawpy.imread(str(path)) as raw:
            green = raw.raw_image_visible[0::2, 1::2].astype(float)  # one Bayer plane
        h, w = green.shape
        centre = green[h // 2 - 120: h // 2 + 120, w // 2 - 120: w // 2 + 120]
        return float(np.mean(np.abs(np.diff(centre, axis=1))))

    assert detail(blurred) < 0.8 * detail(sharp)
    info = read_capture_info(blurred)["simulation"]
    assert info["moved"] and info["blur_deg"] == pytest.approx(4.0) and info["joint_range_deg"]["S3"] == 4.0
    assert not read_capture_info(sharp)["simulation"]["moved"]
