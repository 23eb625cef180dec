"""`btfrig calibrate KIND --device sim` at a terminal: each kind's prompts answered by
putting the target in front of the simulated camera (its control channel's `scene`
command), the part written with quality figures that match the synthetic camera's truth;
a forgotten target refused with the reason; q aborts."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from btfrig.processing.calibration import load_calibration, read_master_dark
from tests.calibrate_pty import CalibrateAtTerminal
from tests.processing_sim import camera


def run_answering(kind: str, out: Path, scenes: list[str], *extra: str) -> tuple[int, dict | None, str]:
    term = CalibrateAtTerminal(kind, out, *extra)
    for scene in scenes:
        term.answer(scene)
    code, stdout = term.finish()
    return code, (json.loads(stdout) if stdout.strip() else None), term.text


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """One calibration made kind by kind at the terminal, as a technician makes it."""
    cal = tmp_path_factory.mktemp("calibrate") / "cal"
    runs = {}
    for kind, scenes in (("geometry", ["charuco holder", "sample"]), ("flat", ["white holder"]),
                         ("colour", ["colorchecker holder"]), ("dark", ["dark"])):
        runs[kind] = run_answering(kind, cal, scenes)
    return cal, runs


def test_geometry_session_poses_the_board_with_the_rig(made, tmp_path: Path) -> None:
    cal, runs = made
    code, figures, text = runs["geometry"]
    assert code == 0, text[-3000:]
    assert "Clamp the ChArUco board" in text and "put the sample holder back" in text
    assert figures["views"] == 10 and figures["rms_px"] < 0.1 and figures["coverage"] >= 0.5
    assert len(figures["per_view_rms_px"]) == 10
    geometry = json.loads((cal / "geometry.json").read_text())
    k, k_true = np.array(geometry["camera_matrix"]), camera(tmp_path, downscale=4).camera_matrix  # `sim serve`'s camera
    assert abs(k[0, 0] / k_true[0, 0] - 1) < 0.005 and abs(k[1, 1] / k_true[1, 1] - 1) < 0.005
    assert "world_to_camera" in geometry  # the camera placed in the rig from the holder's markers
    assert len(list((cal / "frames" / "charuco").iterdir())) == 10 and len(list((cal / "frames" / "home").iterdir())) == 1
    index = yaml.safe_load((cal / "calibration.yaml").read_text())
    assert index["quality"]["geometry"]["rms_px"] == figures["rms_px"]


def test_flat_then_colour_sessions(made) -> None:
    cal, runs = made
    code, flat, text = runs["flat"]
    assert code == 0, text[-3000:]
    assert flat["frames"] == 2 and flat["rms_residual"] < 0.05
    assert abs(flat["light_intensity"][1] / 18000 - 1) < 0.02  # 60 000 e-/s × 0.30 DN/e- (docs/camera-simulator.md)
    code, colour, text = runs["colour"]
    assert code == 0, text[-3000:]
    assert len(colour["delta_e2000"]) == 24
    assert colour["delta_e2000_mean"] < 1.0 and colour["delta_e2000_max"] < 3.0
    assert max(colour["delta_e2000"]) == colour["delta_e2000_max"]
    assert (cal / "colour.json").exists() and (cal / "frames" / "colorchecker").is_dir()


def test_dark_session_and_the_whole_calibration_loads(made) -> None:
    cal, runs = made
    code, dark, text = runs["dark"]
    assert code == 0, text[-3000:]
    assert "Take the lens cap off" in text
    master = read_master_dark(cal / "dark.npz")
    assert dark["frames"] == master.frames == 4 and dark["hot_pixels"] == int(master.hot.sum()) > 0
    assert abs(dark["median_dn"]) < 5 and dark["std_dn"] > 0
    assert len(list((cal / "frames" / "dark").iterdir())) == 4
    loaded = load_calibration(cal)  # what `btfrig process --calibration` reads
    assert loaded.dark is not None and loaded.geometry.views == 10 and loaded.sha256
    assert set(yaml.safe_load((cal / "calibration.yaml").read_text())["quality"]) == {"geometry", "flat", "colour", "dark"}


def test_a_forgotten_lens_cap_is_refused(tmp_path: Path) -> None:
    cal = tmp_path / "cal"
    code, dark, text = run_answering("dark", cal, ["white holder"], "--shots", "2")  # the cap left off
    assert code == 1, text[-3000:]
    assert dark == {"part": "dark", "file": None, "refused": dark["refused"]}
    assert "light reaches the sensor" in dark["refused"] and "lens cap" in dark["refused"]
    assert not (cal / "dark.npz").exists() and not (cal / "calibration.yaml").exists()
    assert len(list((cal / "frames" / "dark").iterdir())) == 2  # kept, to see what went wrong


def test_a_missing_board_is_refused_and_q_aborts(tmp_path: Path) -> None:
    cal = tmp_path / "cal"
    code, result, text = run_answering("geometry", cal, ["sample", "sample"], "--shots", "6")  # board never clamped
    assert code == 1, text[-3000:]
    assert "usable ChArUco views" in result["refused"] and not (cal / "geometry.json").exists()
    term = CalibrateAtTerminal("flat", cal)
    term.wait_for(r"\? ")
    term.type("q")
    code, _ = term.finish()
    assert code == 2 and "aborted at the prompt" in term.text
    code, _, text = run_answering("colour", tmp_path / "empty", [])  # colour before flat: refused before shooting
    assert code == 2 and "calibrate flat" in text


def test_a_dark_on_the_real_firmware_in_simavr(tmp_path: Path, firmware_elf: Path) -> None:
    """The runner's moves, shots and exposure holds as the firmware ELF takes them."""
    cal = tmp_path / "cal"
    code, dark, text = run_answering("dark", cal, ["dark"], "--shots", "2", "--firmware", str(firmware_elf))
    assert code == 0, text[-3000:]
    assert dark["frames"] == 2 and abs(dark["median_dn"]) < 5
    assert read_master_dark(cal / "dark.npz").frames == 2


def test_bad_calibrate_arguments_are_one_line_errors(tmp_path: Path, capsys) -> None:
    from btfrig.cli import main

    out = str(tmp_path / "cal")
    for argv, message in ((["flat", "--device", "/dev/ttyACM9", "--out", out], "--incoming DIR"),
                          (["flat", "--device", "/dev/ttyACM9", "--incoming", out, "--firmware", "x.elf", "--out", out],
                           "go with --device sim"),
                          (["dark", "--device", "sim", "--shots", "0", "--out", out], "--shots must be at least 1"),
                          (["flat", "--device", "sim", "--light-deg", "175", "--out", out], "outside S4's travel")):
        assert main(["calibrate", *argv]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and message in err, (argv, err)
