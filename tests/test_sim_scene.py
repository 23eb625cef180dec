"""`btfrig sim serve`'s `scene` command: what the synthetic camera renders, switched from
the control channel (stdin), so a calibration session's prompts can be answered."""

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

from btfrig.link.riglink import RigLink
from btfrig_sim.camera import read_capture_info
from btfrig_sim.scene import SceneError, parse_scene


class Served:
    """`btfrig sim serve` with a pipe on its control channel and a live event list."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen([sys.executable, "-m", "btfrig.cli", "sim", "serve", *args],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True, bufsize=1)
        first = self.proc.stdout.readline()  # type: ignore[union-attr]
        assert first.startswith("serial: "), (first, self.proc.stderr.read())  # type: ignore[union-attr]
        self.port = first.split(": ", 1)[1].strip()
        self.events: list[dict] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:  # type: ignore[union-attr]
            if line.startswith("{"):
                self.events.append(json.loads(line))

    def wait(self, pred, what: str, timeout_s: float = 120.0) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            for ev in list(self.events):
                if pred(ev):
                    return ev
            assert time.monotonic() < deadline, f"no {what} within {timeout_s} s: {self.events[-3:]}"
            time.sleep(0.05)

    def control(self, line: str) -> dict:
        self.proc.stdin.write(line + "\n")  # type: ignore[union-attr]
        self.proc.stdin.flush()  # type: ignore[union-attr]
        return self.wait(lambda e: e["ev"] == "ack" and e["command"] == " ".join(line.split()), f"ack of {line!r}")

    def close(self) -> None:
        self.proc.terminate()
        assert self.proc.wait(timeout=30) == 0, self.proc.stderr.read()  # type: ignore[union-attr]
        self._reader.join(timeout=10)


def test_the_scene_command_switches_what_the_camera_renders(tmp_path: Path) -> None:
    raw_dir = tmp_path / "raw"
    served = Served(["--twin", "--control", "--camera", str(raw_dir)])
    try:
        with RigLink(served.port) as link:
            assert link.send("M355 S1").errors == []
            shots: dict[str, Path] = {}
            for command in ("scene charuco rx=20 ry=-10 z=0.05", "scene colorchecker holder", "scene white",
                            "scene dark", "scene sample"):
                ack = served.control(command)
                assert ack["ok"], ack
                assert link.send("M240").errors == []
                kind = command.split()[1]
                ev = served.wait(lambda e, k=kind: e["ev"] == "capture" and e["scene"] == k, f"{kind} frame")
                shots[kind] = Path(ev["path"])
            bad = served.control("scene chessboard")
            unknown = served.control("warp 9")
    finally:
        served.close()
    info = {kind: read_capture_info(path)["simulation"] for kind, path in shots.items()}
    assert [info[k]["scene"] for k in shots] == list(shots)
    # the free-standing board is where the command put it, the ColorChecker on the holder
    expected = np.array([[1, 0, 0], [0, np.cos(np.radians(20)), -np.sin(np.radians(20))],
                         [0, np.sin(np.radians(20)), np.cos(np.radians(20))]]) @ \
        np.array([[np.cos(np.radians(-10)), 0, np.sin(np.radians(-10))], [0, 1, 0],
                  [-np.sin(np.radians(-10)), 0, np.cos(np.radians(-10))]])
    np.testing.assert_allclose(info["charuco"]["pose_rotation"], expected, atol=1e-9)
    assert info["charuco"]["pose_translation_m"] == [0.0, 0.0, 0.05]
    assert info["colorchecker"]["pose_translation_m"] == [0.0, 0.0, 0.0]  # on the holder, at the sample's centre
    assert all(not i["moved"] and i["blur_deg"] == 0 for i in info.values())  # the rig stood still
    # the lens cap lets no light in: the dark frame sits at the black level, the white card far above
    means = {}
    for kind, path in shots.items():
        with rawpy.imread(str(path)) as raw:
            means[kind] = float(raw.raw_image_visible.mean())
    assert means["dark"] < 620 < 2000 < means["white"]
    assert not bad["ok"] and "unknown scene 'chessboard'" in bad["error"]
    assert not unknown["ok"] and "unknown control command 'warp'" in unknown["error"]


@pytest.mark.parametrize("words, message", [
    ([], "give one of"),
    (["dark", "rx=3"], "takes no pose"),
    (["charuco", "rx"], "not holder or KEY=VALUE"),
    (["charuco", "tilt=3"], "not holder or KEY=VALUE"),
    (["charuco", "rx=nan"], "not a finite number"),
    (["charuco", "rx=1", "rx=2"], "given twice"),
    (["white", "holder", "z=0.1"], "either holder or a pose"),
])
def test_a_bad_scene_command_is_one_clear_error(words: list[str], message: str) -> None:
    with pytest.raises(SceneError, match=message):
        parse_scene(words)
