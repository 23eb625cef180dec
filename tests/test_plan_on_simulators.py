"""Done-when of the simulator issue: the filipA:filipA plan from `btfrig plan` (121
captures) runs on the firmware in simavr and on the twin, with identical final step
counts (firmware counts and physical motor positions) and 121 shutter events on each;
every exposure without motion, and the session as long as the plan says."""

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
    return quick_filipA_plan(rig_path, tmp_path_factory.mktemp("plan"), exposure_s=0.1)


def run_plan(sim, rig, plan) -> tuple[dict[str, int], dict[str, int], int]:
    with RigLink(sim.path) as link:
        errors = run_lines(link, session_gcode(plan, rig))
        assert errors == []
        counts = link.counts()
    sim.sync()
    ends = [e for e in sim.log.of("exposure") if e["k"] == e["of"] - 1]
    assert len(ends) == 121 and not sim.log.of("camera_busy") and not sim.log.of("camera_buffer_full")
    assert [e["frame"] for e in ends if any(e["steps_during"].values())] == []  # no frame blurred by motion
    light = sim.log.of("light")  # on before the first move, off after the last hold
    simulated = light[-1]["t"] - light[0]["t"]
    print(f"\n{sim.kind}: filipA x filipA (quick rig) plan {plan.total_time_s:.2f} s, simulated {simulated:.2f} s "
          f"({plan.total_time_s / simulated - 1:+.2%})")
    if sim.kind == "twin":
        assert plan.total_time_s == pytest.approx(simulated, rel=0.01)
    else:  # simavr's clock also runs while the host reads each reply and sends the next line
        assert 0.99 * plan.total_time_s <= simulated <= 1.15 * plan.total_time_s
    return counts, sim.motor_steps(), sim.shutters()


@pytest.mark.firmware
def test_filipA_plan_runs_identically_on_firmware_and_twin(planned, firmware_elf: Path) -> None:
    rig, plan = planned
    with TwinRig(rig, speed=0.0) as twin:  # no idle clock: only the firmware's waits take time
        twin_counts, twin_motors, twin_shutters = run_plan(twin, rig, plan)
    with SimavrRig(firmware_elf, rig) as sim:
        fw_counts, fw_motors, fw_shutters = run_plan(sim, rig, plan)
    last = plan.captures[-1].steps
    expected = dict(last)  # the counts come by joint id
    assert fw_counts == twin_counts == expected
    assert fw_motors == twin_motors
    assert fw_shutters == twin_shutters == 121
