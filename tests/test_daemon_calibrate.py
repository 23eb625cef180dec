"""Calibrations through the daemon, over REST only: the prompt comes as an event, the
target is placed on the simulated rig (`POST /api/sim/scene`), the confirm call lets
the calibration shoot, and its quality figures come back; the rig is the calibration's
while it runs; an abort at the prompt frees it."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from btfrig.daemon.client import DaemonClient, DaemonError
from tests.daemon_proc import TOKEN, ServedDaemon


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    served = ServedDaemon(tmp_path_factory.mktemp("calib") / "data")
    yield served
    served.stop()


def answer(client: DaemonClient, calibration_id: str, scenes: list[str], after: int | None = None) -> dict:
    """Follows the events: at each prompt of this calibration, place the next target, confirm."""
    scenes = list(scenes)
    for event in client.events(last_event_id=after, until=("calibration_ended",), timeout_s=300):
        if event.get("calibration") != calibration_id:
            continue
        if event["type"] == "prompt":
            assert event["message"]
            # the same prompt is in the calibration's state, for a page that polls
            assert client.calibration(calibration_id)["prompt"] == {"id": event["prompt"], "message": event["message"]}
            with pytest.raises(DaemonError) as busy:
                client.home()  # the rig is the calibration's while it runs
            assert busy.value.status == 409 and "calibration" in str(busy.value.detail)
            rig = client.rig()  # the truth while the calibration holds the board
            assert rig["connected"] and rig["held_by"]["kind"] == "calibration" and rig["held_by"]["id"] == calibration_id
            client.sim_scene(scenes.pop(0))
            client.confirm(event["prompt"])
        elif event["type"] == "calibration_ended":
            assert not scenes, f"prompts left unanswered: {scenes}"
            return event
    raise AssertionError("the event stream ended before calibration_ended")


def test_flat_then_colour_over_rest(daemon) -> None:
    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as client:
        with pytest.raises(DaemonError) as early:
            client.start_calibration("colour", name="lab")  # the colour matrix needs the flat field first
        assert early.value.status == 409 and "calibrate flat" in str(early.value.detail)
        started = client.start_calibration("flat", name="lab")
        assert started["state"] == "running" and started["shots"] == 2
        with pytest.raises(DaemonError) as twice:
            client.start_calibration("dark", name="lab")
        assert twice.value.status == 409 and "one at a time" in str(twice.value.detail)
        ended = answer(client, "lab", ["white holder"])
        assert ended["state"] == "done", ended
        flat = client.calibration("lab")
        assert flat["frames_shot"] == 2 and flat["figures"]["rms_residual"] < 0.05
        assert abs(flat["figures"]["light_intensity"][1] / 18000 - 1) < 0.02
        client.start_calibration("colour", name="lab")
        ended = answer(client, "lab", ["colorchecker holder"], after=ended["id"])
        assert ended["state"] == "done", ended
        colour = client.calibration("lab")["figures"]
        assert len(colour["delta_e2000"]) == 24 and colour["delta_e2000_mean"] < 1.0
        assert client._call("GET", "/api/calibrations") == ["lab"]
        assert (daemon.data / "calibrations" / "lab" / "colour.json").exists()
        assert client.rig()["connected"]  # the bench has the rig back


def test_abort_at_the_prompt_and_bad_requests(daemon) -> None:
    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as client:
        client.start_calibration("dark", name="capped")
        for event in client.events(timeout_s=120):
            if event["type"] == "prompt" and event.get("calibration") == "capped":
                break
        client.abort_calibration("capped")
        for event in client.events(last_event_id=event["id"], timeout_s=120):
            if event["type"] == "calibration_ended" and event["calibration"] == "capped":
                assert event["state"] == "aborted"
                break
        state = client.calibration("capped")
        assert state["state"] == "aborted" and state["prompt"] is None
        assert not (daemon.data / "calibrations" / "capped" / "dark.npz").exists()
        with pytest.raises(DaemonError) as again:
            client.abort_calibration("capped")
        assert again.value.status == 409
        with pytest.raises(DaemonError) as missing:
            client.calibration("nope")
        assert missing.value.status == 404
        for body, field in (({"kind": "lens"}, "kind"), ({"kind": "flat", "shots": 0}, "shots"),
                            ({"kind": "flat", "name": "../x"}, "name"), ({"kind": "flat", "light_deg": 179.0}, "light_deg")):
            with pytest.raises(DaemonError) as bad:
                client._call("POST", "/api/calibrations", json=body)
            assert bad.value.status == 422 and bad.value.detail[0]["field"] == field, (body, bad.value.detail)
        with pytest.raises(DaemonError) as scene:
            client.sim_scene("chessboard")
        assert scene.value.status == 422 and "unknown scene 'chessboard'" in json.dumps(scene.value.detail)
        assert client.home()["ok"]


def test_an_abort_between_shots_stops_before_the_next_move(daemon) -> None:
    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as client:
        client.start_calibration("geometry", name="halfway")
        aborted = False
        for event in client.events(timeout_s=300):
            if event.get("calibration") != "halfway":
                continue
            if event["type"] == "prompt":
                client.sim_scene("charuco holder")
                client.confirm(event["prompt"])
            elif event["type"] == "calibration_frame" and not aborted:
                client.abort_calibration("halfway")  # no prompt open: the runner stops at its next move or shot
                aborted = True
            elif event["type"] == "calibration_ended":
                break
        state = client.calibration("halfway")
        assert state["state"] == "aborted" and state["frames_shot"] < 10, state
        assert not (daemon.data / "calibrations" / "halfway" / "geometry.json").exists()
        assert client.rig()["connected"]
