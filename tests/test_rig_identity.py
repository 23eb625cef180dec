"""A board built for another rig is refused at connect, with the rig file key that differs.

The firmware reports what its build fixed (DIR inversion, switches, home sides, switch
polarity, and the rig it was built for) as the last line of M503; the host's
check_rig_settings compares it with the rig file. The end-to-end tests build a real ELF
from another rig file into a temporary folder, run it in simavr and connect with the
default rig, and do the same with the twin made for that other rig.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import yaml

from btfrig.link.plan_gcode import check_rig_settings, rig_setup_gcode
from btfrig.link.rig_identity import RigMismatchError, build_report, check_rig_build
from btfrig.link.riglink import RigLink
from btfrig.rig import Rig, load_rig
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin import FirmwareTwin
from btfrig_sim.twin.rig import TwinRig

DEFAULT_REPORT = "; rig azari2017: X I0 H-1 L1 Y I0 H-1 L1 Z I0 H0 A I0 H-1 L1"


def _variant(rig_path: Path, folder: Path, name: str, change) -> Rig:
    data = yaml.safe_load(rig_path.read_text())
    data["name"] = name
    change(data["joints"])
    out = folder / f"{name}.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_rig(out)


@pytest.fixture(scope="module")
def other_rig(rig_path: Path, tmp_path_factory: pytest.TempPathFactory) -> Rig:
    """The default rig with the light arm's direction inverted and S1 homing at its max."""
    def change(joints: dict) -> None:
        joints["S4"]["invert_direction"] = True
        joints["S1"]["endstop"]["home"] = "max"
    return _variant(rig_path, tmp_path_factory.mktemp("rig"), "other-rig", change)


@pytest.fixture(scope="module")
def other_elf(repo: Path, other_rig: Rig, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A real firmware ELF built from the other rig file, in a temporary build folder."""
    out = tmp_path_factory.mktemp("other-build")
    result = subprocess.run([str(repo / "scripts" / "build-firmware.sh"), "--rig", str(other_rig.path),
                             "--out", str(out)], cwd=repo, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return out / "firmware.elf"


def _m503(port: str) -> list[str]:
    with RigLink(port) as link:
        return link.send("M503").lines


def test_the_twin_reports_what_the_firmware_build_fixed() -> None:
    twin = FirmwareTwin()
    twin.read()
    twin.feed(b"M503\n")
    lines = twin.read().decode().splitlines()
    assert lines[-2:] == ["echo:" + DEFAULT_REPORT, "ok"]


def test_the_report_of_a_rig_file_is_the_default_boards(rig_path: Path) -> None:
    rig = load_rig(rig_path)
    assert build_report(rig) == DEFAULT_REPORT
    check_rig_build(rig, ["echo:M211 S1", "echo:" + DEFAULT_REPORT])


@pytest.mark.parametrize(("name", "change", "key", "wants", "board"), [
    ("inverted", lambda j: j["S4"].update(invert_direction=True), "joints.S4.invert_direction",
     "A's direction inverted", "A's direction not inverted"),
    ("home-max", lambda j: j["S2"]["endstop"].update(home="max"), "joints.S2.endstop.home",
     "Y homing at max", "Y homing at min"),
    ("active-high", lambda j: j["S1"]["endstop"].update(active_low=False), "joints.S1.endstop.active_low",
     "X's switches active high", "X's switches active low"),
    ("no-switch", lambda j: j["S4"].update(endstop=None), "joints.S4.endstop",
     "A without switches", "A homing at min"),
])
def test_each_compiled_in_setting_that_differs_is_named(rig_path: Path, tmp_path: Path, name, change, key,
                                                        wants, board) -> None:
    rig = _variant(rig_path, tmp_path, name, change)
    with pytest.raises(RigMismatchError) as err:
        check_rig_build(rig, ["echo:" + DEFAULT_REPORT])
    message = str(err.value)
    assert f"{key} wants {wants}, but the board was built for rig 'azari2017' with {board}" in message
    assert str(rig.path) in message and "scripts/build-firmware.sh --rig" in message


def test_a_variant_with_the_same_wiring_is_accepted(rig_path: Path, tmp_path: Path) -> None:
    rig = _variant(rig_path, tmp_path, "quick", lambda j: j["S2"].update(max_speed_deg_s=25.5))
    check_rig_build(rig, ["echo:" + DEFAULT_REPORT])  # the name alone does not refuse


def test_a_board_that_does_not_report_its_rig_is_refused(rig_path: Path) -> None:
    with pytest.raises(RigMismatchError, match="does not say which rig it was built for"):
        check_rig_settings(load_rig(rig_path), ["echo:M211 S1"])


def _assert_refused(lines: list[str], default: Rig) -> None:
    with pytest.raises(RigMismatchError) as err:
        check_rig_settings(default, lines)
    message = str(err.value)
    assert "joints.S1.endstop.home wants X homing at min" in message, message
    assert "built for rig 'other-rig' with X homing at max" in message, message


def test_an_elf_built_for_another_rig_is_refused_at_connect(other_elf: Path, other_rig: Rig, rig_path: Path) -> None:
    default = load_rig(rig_path)
    with SimavrRig(other_elf, default) as sim:
        with RigLink(sim.path) as link:
            for line in rig_setup_gcode(default):  # everything pushable is pushed ...
                assert link.send(line).errors == [], line
            lines = link.send("M503").lines
    assert "echo:; rig other-rig: X I0 H1 L1 Y I0 H-1 L1 Z I0 H0 A I1 H-1 L1" in lines
    _assert_refused(lines, default)  # ... and the compiled-in wiring still refuses
    check_rig_build(other_rig, lines)  # the board fits the rig file it was built from


def test_the_twin_made_for_another_rig_is_refused_the_same_way(other_rig: Rig, rig_path: Path) -> None:
    with TwinRig(other_rig) as twin:
        lines = _m503(twin.path)
    _assert_refused(lines, load_rig(rig_path))
