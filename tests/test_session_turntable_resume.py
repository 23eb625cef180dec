"""A runner killed (SIGKILL) in the middle of a turntable move, its board still powered:
resume finds where the switchless turntable stands by itself whenever the board was not
reset (its auto-reset off: no boot banner, and its shutter count since boot is the
journal's), and asks the technician (`--turntable-deg`) only when the board did reset,
so the count is truly lost. Both on the twin on a pty, with the synthetic camera; the
runner is the real `btfrig session` in its own process.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from btfrig.session import read_journal
from tests.sessionrun import btfrig, check_complete_dataset, make_plan, small_scheme
from tests.test_session_faults import TetheredTwin

REPO = Path(__file__).resolve().parents[1]
TIMING = ("--frame-timeout", "30", "--no-progress")


def _killed_mid_turntable_move(tmp_path: Path, rig_path: Path, *, reset_on_open: bool):
    scheme = small_scheme(tmp_path, rings=((35.0, 3),))
    plan_file, plan = make_plan(rig_path, f"{scheme}:{scheme}", tmp_path)
    rig = TetheredTwin(rig_path, tmp_path / "camera")
    rig.twin._pty.reset_on_open = reset_on_open  # a Mega with its auto-reset cut, or not
    dataset = tmp_path / "dataset"
    killed = subprocess.run([sys.executable, "-m", "tests.kill_mid_move", "session", "run", "--plan", str(plan_file),
                             "--device", rig.twin.path, "--frames", str(rig.folder), "--out", str(dataset),
                             "--darks", "1", *TIMING], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert killed.returncode == -9, killed.stderr
    records = read_journal(dataset / "journal.jsonl").records
    moves = [r for r in records if r["type"] in ("move", "move_sent")]
    last = moves[-1]
    assert last["type"] == "move" and last["from"]["S3"] != last["to"]["S3"], last  # killed mid-move
    return rig, dataset, plan


@pytest.mark.parametrize("reset_on_open", [False, True], ids=["board-kept-power", "board-reset-on-open"])
def test_a_kill_mid_turntable_move_asks_for_the_turntable_only_when_the_board_reset(
        tmp_path: Path, rig_path: Path, reset_on_open: bool) -> None:
    rig, dataset, plan = _killed_mid_turntable_move(tmp_path, rig_path, reset_on_open=reset_on_open)
    try:
        resumed = subprocess.run(btfrig("session", "resume", dataset, *TIMING), capture_output=True, text=True,
                                 timeout=600, stdin=subprocess.DEVNULL)
        records = read_journal(dataset / "journal.jsonl").records
        faults = [r["code"] for r in records if r["type"] == "fault"]
        if not reset_on_open:
            assert resumed.returncode == 0, resumed.stderr + resumed.stdout
            assert "turntable_unknown" not in faults
            kept = [r for r in records if r["type"] == "board_kept_counts"]
            assert len(kept) == 1 and not any(r["type"] == "turntable_set" for r in records)
            check_complete_dataset(dataset, plan, darks=1)
        else:
            # The reset took the board's count: where the turntable stands is truly unknown.
            assert resumed.returncode == 3, resumed.stderr + resumed.stdout
            assert faults[-1] == "turntable_unknown" and "--turntable-deg" in resumed.stdout + resumed.stderr
            assert not any(r["type"] == "board_kept_counts" for r in records)
    finally:
        rig.stop()
