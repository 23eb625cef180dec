"""Done-when: the runner killed (SIGKILL, a real process) at 20 random points of a session
on the twin, resumed each time with `btfrig session resume`, ends with every capture
exactly once, each frame showing the pose it was planned for, and a valid journal and
manifest.

The twin runs in its own `btfrig sim serve` process, as the board stays powered while
the host dies; its idle clock runs fast, so a move under way when the host died has
ended by the time the next runner opens the port.
"""

from __future__ import annotations

import random
import signal
import subprocess
from pathlib import Path

import pytest

from btfrig.session import read_journal
from tests.sessionrun import (SimServe, btfrig, check_complete_dataset, journal_lines, make_plan, small_scheme,
                              stopped_for_the_turntable, turntable_deg_from_the_rig, wait_until)

KILLS = 20


def stored_frames(dataset: Path) -> int:
    try:
        return (dataset / "journal.jsonl").read_bytes().count(b'"type":"frame_stored"')
    except FileNotFoundError:
        return 0


def test_sigkill_at_20_random_points_then_resume_gives_every_capture_once(rig_path: Path, tmp_path: Path) -> None:
    scheme = small_scheme(tmp_path)
    plan_file, plan = make_plan(rig_path, f"{scheme}:{scheme}", tmp_path)
    camera = tmp_path / "camera"
    dataset = tmp_path / "dataset"
    rng = random.Random(20261216)
    timing = ["--frame-timeout", "30", "--no-progress"]
    with SimServe(rig_path, camera, args=("--speed", "50", "--camera-downscale", "8", "--control")) as sim:
        proc = subprocess.Popen(btfrig("session", "run", "--plan", plan_file, "--device", sim.port, "--frames", camera,
                                       "--out", dataset, "--darks", "1", *timing),
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        kills = []
        operator = 0  # resumes that stopped for the operator (the runner died while sending a turntable move)

        def resume(*extra: object) -> subprocess.Popen:
            return subprocess.Popen(btfrig("session", "resume", dataset, *timing, *extra),
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)

        while len(kills) < KILLS:
            # A random point: after 0-1 more frames are stored, then 0-8 more records.
            stored = stored_frames(dataset) + rng.randint(0, 1)
            wait_until(lambda: stored_frames(dataset) >= stored or proc.poll() is not None, 240, f"{stored} frames")
            target = journal_lines(dataset) + rng.randint(0, 8)
            wait_until(lambda: journal_lines(dataset) >= target or proc.poll() is not None, 240,
                       f"journal line {target}")
            if proc.poll() == 3 and stopped_for_the_turntable(dataset):
                # The runner cannot know where the switchless turntable stands: the
                # operator reads it off and says so.
                proc.stderr.close()
                operator += 1
                proc = resume("--turntable-deg", turntable_deg_from_the_rig(sim, rig_path))
                continue
            assert proc.poll() is None, f"the session ended before kill {len(kills) + 1}: {proc.stderr.read()}"
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            proc.stderr.close()
            kills.append(journal_lines(dataset))
            records = read_journal(dataset / "journal.jsonl").records  # valid after every kill
            assert records[0]["type"] == "start"
            proc = resume()
        _, err = proc.communicate(timeout=600)
        if proc.returncode == 3 and stopped_for_the_turntable(dataset):
            operator += 1
            proc = resume("--turntable-deg", turntable_deg_from_the_rig(sim, rig_path))
            _, err = proc.communicate(timeout=600)
        assert proc.returncode == 0, err
    check_complete_dataset(dataset, plan, darks=1)
    # Some kills fell before a runner had written anything (while Python started):
    # those runs left no `start`.
    runs = [r for r in read_journal(dataset / "journal.jsonl").records if r["type"] == "start"]
    assert KILLS // 2 < len(runs) <= KILLS + 1 + operator and all(r["resumed"] for r in runs[1:])
    assert len(set(kills)) >= KILLS // 2  # and the others at many different stages
    status = subprocess.run(btfrig("session", "status", dataset, "--json"), capture_output=True, text=True, check=True)
    assert '"status": "complete"' in status.stdout
