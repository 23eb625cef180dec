"""A plan as G-code: targets the firmware lands on to the step, and the backlash approach."""

from __future__ import annotations

from fractions import Fraction

import pytest

from btfrig.link.plan_gcode import (GcodeError, capture_blocks, degrees_for_steps, firmware_steps, rig_setup_gcode,
                               session_gcode)
from btfrig.planning.planner import build_plan
from btfrig.rig import load_rig


@pytest.fixture(scope="module")
def rig(rig_path):
    return load_rig(rig_path)


@pytest.fixture(scope="module")
def plan(rig):
    return build_plan(rig, "filipA:filipA", "shift")


def test_six_decimals_land_on_the_same_step(rig) -> None:
    for joint in rig.joints.values():
        spd = joint.steps_per_degree
        for steps in range(-3000, 3000, 7):
            text = degrees_for_steps(steps, spd)
            whole, frac = text.lstrip("-").split(".")
            udeg = int(whole) * 1_000_000 + int(frac)
            assert firmware_steps(-udeg if text.startswith("-") else udeg, spd) == steps
            assert len(frac) == 6


def test_too_fine_a_ratio_is_refused_with_its_place() -> None:
    with pytest.raises(GcodeError, match="capture 3 S1: 1 steps cannot be written"):
        degrees_for_steps(1, Fraction(3_000_001, 1), where="capture 3 S1")


def test_every_capture_moves_waits_and_shoots(rig, plan) -> None:
    blocks = capture_blocks(plan, rig)
    assert len(blocks) == len(plan.captures) == 121
    for block, cap in zip(blocks, plan.captures):
        assert block.lines[-3:] == ["M400", "M240 P500", "G4 P421"]  # the hold: exposure + margin
        target = block.lines[-4]
        words = dict((w[0], w[1:]) for w in target.split()[1:])
        for joint_id, joint in rig.joints.items():
            udeg = round(Fraction(words[joint.gcode_axis]) * 1_000_000)
            assert firmware_steps(udeg, joint.steps_per_degree) == cap.steps[joint_id]


def test_an_axis_ending_downwards_overshoots_by_its_backlash_first(rig, plan) -> None:
    blocks = capture_blocks(plan, rig)
    previous = plan.start_steps
    seen = 0
    for block, cap in zip(blocks, plan.captures):
        down = [j for j in rig.joints if rig.joints[j].backlash_deg > 0 and cap.steps[j] < previous[j]]
        assert (len(block.lines) == 5) == bool(down)
        seen += bool(down)
        previous = cap.steps
    assert seen > 0


def test_the_session_homes_lights_and_ends_dark(rig, plan) -> None:
    lines = session_gcode(plan, rig)
    setup = rig_setup_gcode(rig)
    assert lines[:len(setup) + 2] == setup + ["G28", "G28 Z P"]  # the rig file first, then homing
    assert "M203 X40 Y40 Z60 A15" in setup and "M201 X80 Y80 Z120 A30" in setup
    assert "M355 S1" in lines[:len(setup) + 6] and lines[-1] == "M355 S0"
    assert sum(1 for ln in lines if ln.startswith("M240")) == 121


def test_one_rule_reads_a_move_back_into_steps_as_the_firmware_rounds_it(rig) -> None:
    from btfrig.link.plan_gcode import g1_steps
    from btfrig.link.rigclient import RigClient

    targets = {"S1": -4321, "S2": 777, "S3": 123457, "S4": -2}
    line = "G1 " + " ".join(rig.joints[j].gcode_axis + degrees_for_steps(s, rig.joints[j].steps_per_degree)
                            for j, s in targets.items())
    assert g1_steps(rig, line, {}) == targets
    # A line naming some joints leaves the others where they are; the rig client reads
    # moves with the same rule (its steps_of_move is this function).
    s3 = rig.joints["S3"]
    part = f"G1 {s3.gcode_axis}{degrees_for_steps(-5, s3.steps_per_degree)}"
    assert g1_steps(rig, part, targets) == {**targets, "S3": -5}
    assert RigClient(None, rig).steps_of_move(part, targets) == g1_steps(rig, part, targets)  # no I/O here
