"""Done-when of the simulator issue: the filipA:filipA plan from `btfrig plan` (121
captures) runs on the firmware in simavr and on the twin, with identical final step
counts (firmware counts and physical motor positions) and 121 shutter events on each."""

from __future__ import annotations

from pathlib import Path

import pytest

from btfrig.link.plan_gcode import session_gcode
from btfrig.link.riglink import RigLink
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig
from tests.simrun import quick_filipA_plan, run_lines


@pytest.fixture(scope="module")
def planned(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    return quick_filipA_plan(rig_path, tmp_path_factory.mktemp("plan"))


def run_plan(sim, rig, plan) -> tuple[dict[str, int], dict[str, int], int]:
    with RigLink(sim.path) as link:
        errors = run_lines(link, session_gcode(plan, rig))
        assert errors == []
        counts = link.counts()
    return counts, sim.motor_steps(), sim.shutters()


@pytest.mark.firmware
def test_filipA_plan_runs_identically_on_firmware_and_twin(planned, firmware_elf: Path) -> None:
    rig, plan = planned
    with TwinRig(rig) as twin:
        twin_counts, twin_motors, twin_shutters = run_plan(twin, rig, plan)
    with SimavrRig(firmware_elf, rig) as sim:
        fw_counts, fw_motors, fw_shutters = run_plan(sim, rig, plan)
    last = plan.captures[-1].steps
    expected = dict(last)  # the counts come by joint id
    assert fw_counts == twin_counts == expected
    assert fw_motors == twin_motors
    assert fw_shutters == twin_shutters == 121
