"""One replay of the journal (btfrig.session.replay), read the same by everyone: a
session whose lost-step check invalidated stored captures shows the same counts (done,
to retake) live in the engine, through `btfrig session status`, through the dataset's
own summary and in a new engine opened to resume it; and importing the session's data
modules loads neither the engine nor the link."""

from __future__ import annotations

import json
import subprocess
import sys

from btfrig.session import Dataset, replay, summarize
from btfrig.session.engine import RunEngine
from tests.sessionrun import btfrig, check_complete_dataset
from tests.test_session_faults import finish, session, small_plan  # noqa: F401 (fixtures)


def test_invalidated_captures_count_the_same_everywhere(session, small_plan) -> None:  # noqa: F811
    s = session(step_check_every=3)
    s.on("shutter", lambda ev: s.rig.twin.stall("X", 0.5), capture=1)  # S1 loses steps from here
    s.engine.start()
    assert s.wait_state("paused") == "paused" and s.engine.status()["fault"]["code"] == "stall"
    invalidated = [e for e in s.events if e["type"] == "invalidated"]
    assert invalidated and invalidated[0]["shots"], "the step check invalidated nothing: the test did not test"
    retake = sorted(invalidated[0]["shots"])
    live = s.engine.status()
    summary = Dataset.open(s.root).summary()
    status = json.loads(subprocess.run(btfrig("session", "status", s.root, "--json"), capture_output=True,
                                       text=True, check=True).stdout)
    reopened = RunEngine(Dataset.open(s.root), connect=lambda: None, frames=s.engine.frames).status()
    frames_stored = sum(1 for e in s.events if e["type"] == "frame_stored" and e["shot"].startswith("capture:"))
    assert summary.captures_done == frames_stored - len([k for k in retake if k.startswith("capture:")])
    assert live["captures_stored"] == status["captures_stored"] == reopened["captures_stored"] \
        == summary.captures_done
    assert sorted(status["to_retake"]) == sorted(summary.to_retake) == retake
    assert status["status"] == "in_progress"
    s.rig.twin.stall("X", 0.0)  # the technician fixed the joint; resume retakes exactly those
    finish(s, small_plan[1])
    done = Dataset.open(s.root).summary()
    assert done.status == "complete" and done.to_retake == [] and done.captures_done == len(small_plan[1].captures)
    check_complete_dataset(s.root, small_plan[1], darks=1)


def test_a_retake_stored_again_leaves_the_list_and_counts_once() -> None:
    records = [{"seq": 0, "type": "start", "darks": 0},
               {"seq": 1, "type": "frame_stored", "shot": "capture:0", "file": "raw/capture-00000.dng"},
               {"seq": 2, "type": "frame_stored", "shot": "capture:1", "file": "raw/capture-00001.dng"},
               {"seq": 3, "type": "invalidated", "shots": ["capture:0", "capture:1"], "reason": "lost steps"},
               {"seq": 4, "type": "frame_stored", "shot": "capture:0", "file": "raw/capture-00000.dng"}]
    summary = summarize(replay(records), ["capture:0", "capture:1"])
    assert (summary.captures_done, summary.to_retake, summary.pending) == (1, ["capture:1"], ["capture:1"])
    assert summary.last_frame == "raw/capture-00000.dng" and summary.status == "in_progress"


def test_reading_a_session_loads_neither_the_engine_nor_the_link() -> None:
    code = ("import sys\n"
            "import btfrig.session.journal, btfrig.session.dataset, btfrig.session.replay, btfrig.processing.pipeline\n"
            "loaded = sorted(m for m in sys.modules if m.startswith(('btfrig.session.engine', 'btfrig.link',\n"
            "                'btfrig.session.device', 'btfrig.session.processing_hook')))\n"
            "print(loaded)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out
