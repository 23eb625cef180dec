"""The rig file pushed at connect: the firmware (in simavr) and the twin take every
setting, report it back through M503, and then land a move on the steps the host's
own ratios give. A rig file that differs from the firmware's built-in defaults proves
the push, not the defaults, did it."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from btfrig.link.plan_gcode import GcodeError, check_rig_settings, degrees_for_steps, rig_setup_gcode
from btfrig.link.rig_identity import build_report
from btfrig.planning import joint_steps
from btfrig.rig import load_rig
from btfrig.link.riglink import RigLink
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig


@pytest.fixture(scope="module")
def other_rig(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    """The default rig with other microsteps, another gear, limits and speeds."""
    data = yaml.safe_load(rig_path.read_text())
    data["name"] = "pushed"
    data["joints"]["S1"]["microsteps"] = 8
    data["joints"]["S3"]["gear"] = {"driven_teeth": 3, "pinion_teeth": 1}
    data["joints"]["S4"]["gear"] = {"driven_teeth": 100, "pinion_teeth": 10}
    data["joints"]["S4"]["travel_deg"] = {"min": 12.5, "max": 150.0}
    data["joints"]["S2"]["max_speed_deg_s"] = 25.5
    data["joints"]["S2"]["endstop"]["min_deg"] = -81.25
    out = tmp_path_factory.mktemp("rig") / "pushed.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return load_rig(out)


def push_and_move(port: str, rig) -> tuple[list[str], dict[str, int], dict[str, int]]:
    targets = {"S1": 7.3, "S2": -12.0, "S3": 95.0, "S4": 47.25}
    want = {j: joint_steps.angle_to_steps(rig.joints[j], d) for j, d in targets.items()}
    with RigLink(port) as link:
        for line in rig_setup_gcode(rig):
            assert link.send(line).errors == [], line
        report = link.send("M503").lines
        move = " ".join(rig.joints[j].gcode_axis + degrees_for_steps(want[j], rig.joints[j].steps_per_degree)
                        for j in targets)
        assert link.send(f"G1 {move}").errors == []
        link.send("M400")
        counts = link.counts()
    return report, counts, want


def test_the_setup_lines_are_the_rig_file(other_rig) -> None:
    lines = rig_setup_gcode(other_rig)
    assert "M350 X8 Y16 Z16 A16" in lines
    assert "M730 Z S200 T3 P1" in lines and "M730 A S200 T100 P10" in lines
    assert "M731 X-82 Y-81.25 A8" in lines
    assert "M203 X40 Y25.5 Z60 A15" in lines
    assert "M208 S1 X-80 Y-80 Z-370 A12.5" in lines and "M208 X80 Y80 Z370 A150" in lines


def test_the_twin_takes_the_pushed_rig(other_rig) -> None:
    with TwinRig() as twin:  # the twin starts from the default rig, like the firmware
        report, counts, want = push_and_move(twin.path, other_rig)
    check_rig_settings(other_rig, report)
    assert counts == want


@pytest.mark.firmware
def test_the_firmware_takes_the_pushed_rig_and_reports_it_back(other_rig, firmware_elf: Path) -> None:
    with SimavrRig(firmware_elf) as sim:
        report, counts, want = push_and_move(sim.path, other_rig)
    check_rig_settings(other_rig, report)
    assert counts == want


def test_a_firmware_that_kept_other_settings_is_named(other_rig, rig_path: Path) -> None:
    default = load_rig(rig_path)
    # What a board with defaults reports (it was built for the default rig: same wiring).
    report = ["echo:" + line for line in rig_setup_gcode(default)] + ["echo:" + build_report(default)]
    with pytest.raises(GcodeError, match=r"M350.*the rig file wants 'M350 X8 Y16 Z16 A16'"):
        check_rig_settings(other_rig, report)
