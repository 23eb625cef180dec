"""Done-when of the session issue: on the twin and on the firmware in simavr, the filipA x
filipA session (`btfrig session run --device sim`) ends with 121 frames, each matched to
its capture (the synthetic camera writes the pose it saw into every DNG), none blurred by
motion, and the final step counts equal to the plan's.

The rig is the default one with quicker joints (tests/simrun.quick_rig) so that simavr
covers the plan in little simulated time; the step targets are the real rig's.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from tests.sessionrun import btfrig, check_complete_dataset, make_plan
from tests.simrun import quick_rig


@pytest.fixture(scope="module")
def planned(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("plan")
    rig_file = quick_rig(rig_path, out)
    plan_file, plan = make_plan(rig_file, "filipA:filipA", out)
    assert len(plan.captures) == 121
    return plan_file, plan


@pytest.mark.parametrize("side", ["twin", pytest.param("firmware", marks=pytest.mark.firmware)])
def test_filipA_session_ends_with_121_frames_each_of_its_capture(side: str, planned, tmp_path: Path,
                                                                 request: pytest.FixtureRequest) -> None:
    plan_file, plan = planned
    device = ["--device", "sim"]
    if side == "firmware":
        device += ["--firmware", str(request.getfixturevalue("firmware_elf"))]
    dataset = tmp_path / "dataset"
    done = subprocess.run(btfrig("session", "run", "--plan", plan_file, *device, "--out", dataset, "--darks", "1",
                                 "--no-progress", "--frame-timeout", "120", "--sim-option=--camera-downscale=8"),
                          capture_output=True, text=True, timeout=1500)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "complete: 121 of 121 captures and 2 darks stored" in done.stdout
    manifest = check_complete_dataset(dataset, plan, darks=1)
    last = plan.captures[-1].steps
    assert manifest["captures"][-1]["achieved_steps"] == last
    # The end darks are shot at the last pose, after the lost-step check: the rig ends there.
    assert manifest["darks"][-1]["achieved_steps"] == last
    journal = (dataset / "journal.jsonl").read_text()
    assert '"type":"step_check","time"' in journal and '"ok":true' in journal
    assert '"frame_missing"' not in journal and '"frame_corrupt"' not in journal
