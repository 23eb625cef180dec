"""Done-when of issue 17's serial line, through the whole session: `btfrig session run`
(the run engine, the journal, the frame ledger, the dataset) drives the filipA x filipA
plan (121 captures) through a relay that flips 1 % of the host's bytes and drops 0.1 %
of its lines. Every run must finish, each capture stored once with the frame of its own
pose (the synthetic camera writes the joints' physical angles into each DNG), in three
seeds of three.

Before the fix (a refusal quoting bytes the host never sent was taken for a fault of the
plan) such runs stopped `suspended` after 21 to 97 captures, advising to "fix the rig file
or the plan". The line-level runs of tests/test_noisy_link.py drive RigClient alone;
this one goes through the engine, where that advice came from.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

from btfrig.session import read_journal
from btfrig_sim.noisy_relay import NoisyRelay
from btfrig_sim.camera.dng import read_capture_info
from tests.sessionrun import SimServe, btfrig, check_complete_dataset
from tests.simrun import quick_filipA_plan


@pytest.fixture(scope="module")
def planned(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    out = tmp_path_factory.mktemp("noisy-plan")
    rig, plan = quick_filipA_plan(rig_path, out)
    return out / "quick-rig.yaml", out / "plan.yaml", plan


@pytest.mark.parametrize("seed", range(3))
def test_a_session_through_a_corrupting_line_finishes_with_every_capture_once_at_its_pose(planned, tmp_path, seed):
    rig_file, plan_file, plan = planned
    camera, dataset = tmp_path / "camera", tmp_path / "dataset"
    with SimServe(rig_file, camera, args=("--speed", "50", "--camera-downscale", "8")) as sim, \
            NoisyRelay(sim.port, corrupt_rate=0.01, drop_rate=0.001, seed=seed) as relay:
        done = subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", relay.path,
                                     "--frames", camera, "--out", dataset, "--darks", "1",
                                     "--frame-timeout", "30", "--no-progress"),
                              capture_output=True, text=True, timeout=1500)
        flipped = relay.stats.flipped_bytes
    assert done.returncode == 0, done.stderr[-2000:]
    assert flipped > 0  # the relay did damage the lines
    check_complete_dataset(dataset, plan, darks=1)
    records = read_journal(dataset / "journal.jsonl").records
    assert not [r for r in records if r["type"] == "fault"], [r for r in records if r["type"] == "fault"][:3]


def test_at_5_percent_a_session_stops_with_line_noise_and_no_wrong_frame(planned, tmp_path):
    """At 5 % a move line arrives whole one time in twenty: the link gives up on a line,
    and the session pauses with `line_noise` (the cable's fault, not the plan's, not a
    lost board), having stored only frames of their own poses."""
    rig_file, plan_file, plan = planned
    camera, dataset = tmp_path / "camera", tmp_path / "dataset"
    with SimServe(rig_file, camera, args=("--speed", "50", "--camera-downscale", "8")) as sim, \
            NoisyRelay(sim.port, corrupt_rate=0.05, drop_rate=0.001, seed=1) as relay:
        done = subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", relay.path,
                                     "--frames", camera, "--out", dataset, "--darks", "1",
                                     "--frame-timeout", "30", "--no-progress"),
                              capture_output=True, text=True, timeout=1500)
    assert done.returncode == 3, done.stderr[-2000:]  # paused for the operator
    records = read_journal(dataset / "journal.jsonl").records
    faults = [r for r in records if r["type"] == "fault"]
    assert faults and faults[-1]["code"] == "line_noise", faults[-3:]
    assert "still garbled after 24 resends" in faults[-1]["message"]
    assert "cable" in faults[-1]["todo"]
    stored = [r for r in records if r["type"] == "frame_stored" and r["shot"].startswith("capture:")]
    by_index = {c.index: c for c in plan.captures}
    for r in stored:
        cap = by_index[int(r["shot"].split(":")[1])]
        info = read_capture_info(dataset / r["file"])["simulation"]
        for joint, deg in cap.joint_deg.items():
            assert abs(info["joint_deg"][joint] - deg) < 1e-6, (cap.index, joint)
