"""A daemon session with `process` (as `btfrig session run --process`): textures are made
while the daemon captures, with the calibration named at create, from the frames the
session stored; over REST only, on the twin, with a calibration made from the synthetic
camera's own target frames (tests/processing_sim.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from btfrig.daemon.client import DaemonClient, DaemonError
from btfrig.processing.calibration import load_calibration
from btfrig.session import read_journal
from tests.daemon_proc import TOKEN
from tests.processing_sim import make_calibration
from tests.test_daemon_frames import follow, serve_with_small_plan


def test_a_session_with_process_makes_textures_while_it_captures(tmp_path: Path, rig_path: Path) -> None:
    daemon, _ = serve_with_small_plan(tmp_path, rig_path)
    try:
        cal = make_calibration(daemon.data / "calibrations" / "lab", downscale=4)  # the daemon's camera's
        with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as c:
            with pytest.raises(DaemonError) as missing:
                c.create_session("small", name="nocal", calibration="nope")
            assert missing.value.status == 422 and missing.value.detail[0]["field"] == "calibration"
            assert "no calibration 'nope'" in missing.value.detail[0]["reason"] and "lab" in missing.value.detail[0]["reason"]
            assert c.create_session("small", name="P", process=True, calibration="lab")["process"] is True
            c.start("P")
            for event in follow(c, "P", ("session_ended",)):
                if event["type"] == "processing_started":
                    # recorded relative to the dataset (docs/processing.md), so a copied dataset finds it
                    assert (daemon.data / "P" / event["calibration"]["directory"]).resolve() == cal.resolve()
                if event["type"] == "frame_stored" and event.get("capture") == 8:
                    c.abort("P")
            state = c.session("P")
            assert state["state"] == "aborted" and state["process"] is True
    finally:
        daemon.stop()
    journal = read_journal(daemon.data / "P" / "journal.jsonl").records
    stored = {r["capture"]: r["sha256"] for r in journal if r["type"] == "frame_stored" and r.get("capture") is not None}
    done = next(r for r in journal if r["type"] == "processing_done")
    assert done["processed"] == len(stored) and not done.get("failed"), done
    processed = [r for r in read_journal(daemon.data / "P" / "processing.jsonl").records if r.get("type") == "processed"]
    sha = load_calibration(cal).sha256
    assert sorted(r["capture"] for r in processed) == sorted(stored)  # each stored capture once
    for r in processed:
        assert r["frame_sha256"] == stored[r["capture"]] and r["calibration_sha256"] == sha
    assert (daemon.data / "P" / "textures.zarr").is_dir()
    # The pipeline ran while the session captured (its run began before the last frame
    # was stored), not after it: on a busy 2-core machine its first texture takes ~25 s.
    last_stored = max(r["time"] for r in journal if r["type"] == "frame_stored")
    pipeline = next(r for r in read_journal(daemon.data / "P" / "processing.jsonl").records if r["type"] == "run")
    assert pipeline["time"] < last_stored, "the pipeline began only after the capture"
