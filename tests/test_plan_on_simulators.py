"""Done-when of the simulator issue: the filipA:filipA plan from `btfrig plan` (121
captures) runs on the firmware in simavr and on the twin, with identical final step
counts (firmware counts and physical motor positions) and 121 shutter events on each."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from btfrig.planning.plan_file import load_plan
from btfrig.link.plan_gcode import session_gcode
from btfrig.link.riglink import RigLink
from btfrig.rig import load_rig
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig
from tests.simrun import quick_rig, run_lines


@pytest.fixture(scope="module")
def planned(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("plan")
    rig_file = quick_rig(rig_path, out)
    plan_file = out / "plan.yaml"
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "plan", "--scheme", "filipA:filipA",
                           "--rig", str(rig_file), "--out", str(plan_file), "--json"],
                          capture_output=True, text=True, check=True)
    assert json.loads(done.stdout)["captures"] == 121
    rig = load_rig(rig_file)
    return rig, load_plan(plan_file)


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
    expected = {rig.joints[j].gcode_axis: last[j] for j in last}
    assert fw_counts == twin_counts == expected
    assert fw_motors == twin_motors
    assert fw_shutters == twin_shutters == 121
