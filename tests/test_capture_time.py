"""The session's time model (btfrig.planning.capture_time and motion_time) against
the twin's clock: the exposure hold, the camera's buffer, and the
plan's estimate of a whole filipA x filipA session within 1 % of the simulated one."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from btfrig.link.plan_gcode import session_gcode, shutter_lines
from btfrig.link.riglink import RigLink
from btfrig.planning.capture_time import ShutterTiming, capture_timeline
from btfrig.planning.planner import build_plan
from btfrig.rig import load_rig
from btfrig_sim.twin.rig import TwinRig
from tests.simrun import run_lines


def test_the_next_move_waits_for_the_exposure_and_its_margin(rig_path: Path) -> None:
    rig = load_rig(rig_path)
    t = ShutterTiming.from_rig(rig)
    # The camera decodes the first IR frame (36.19 ms); the burst goes on 63 ms + one frame.
    assert t.frame_s == pytest.approx(0.03619) and t.tail_s == pytest.approx(0.09919)
    assert t.hold_ms == 421  # ceil(500 + 20 - 99.19 ms)
    assert shutter_lines(rig) == ["M240 P500", "G4 P421"]
    # From the decode to the end of the hold: never less than exposure + margin.
    assert t.tail_s + t.hold_ms / 1000 >= rig.camera.exposure_s + rig.camera.exposure_margin_s
    assert shutter_lines(rig, buffer_wait_ms=250) == ["G4 P250", "M240 P500", "G4 P421"]


def test_a_full_buffer_makes_the_next_shot_wait_for_the_card(rig_path: Path) -> None:
    rig = load_rig(rig_path)
    t = ShutterTiming.from_rig(rig.model_copy(update={"camera": rig.camera.model_copy(
        update={"buffer_frames": 2, "write_s": 3.0})}))
    times = capture_timeline([0.2] * 5, t)
    assert [c.buffer_wait_s > 0 for c in times] == [False, False, True, True, True]
    for k in range(2, 5):  # the shot waits for the frame two back to reach the card, plus the margin
        assert times[k].exposure_start_s == pytest.approx(times[k - 2].written_s + t.margin_s, abs=0.001)
    writes = [c.written_s for c in times]
    assert all(b - a >= t.write_s - 1e-9 for a, b in zip(writes, writes[1:]))  # one card, one write at a time


def slow_card_rig(rig_path: Path, out: Path) -> Path:
    data = yaml.safe_load(rig_path.read_text())
    data["camera"]["buffer_frames"] = 3
    data["camera"]["write_s"] = 3.0  # slower than the captures: the buffer fills
    path = out / "slow-card.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


@pytest.mark.parametrize("card", ["default", "slow"])
def test_the_plans_session_time_is_the_twins_clock(card: str, rig_path: Path, tmp_path: Path) -> None:
    """filipA x filipA on the twin (no idle clock, so host latency adds no time): from the
    light going on before the first move to its going off after the last hold."""
    rig = load_rig(rig_path if card == "default" else slow_card_rig(rig_path, tmp_path))
    plan = build_plan(rig, "filipA:filipA")
    lines = session_gcode(plan, rig)
    assert (card == "slow") == any(line.startswith("G4") and "M240" in nxt for line, nxt in zip(lines, lines[1:]))
    with TwinRig(rig, speed=0.0) as twin:
        with RigLink(twin.path) as link:
            assert run_lines(link, lines) == []
        twin.sync()
        lights = twin.log.of("light")
        assert [e["on"] for e in lights] == [True, False]
        simulated = lights[1]["t"] - lights[0]["t"]
        ends = [e for e in twin.log.of("exposure") if e["k"] == e["of"] - 1]
        assert len(ends) == 121 and not twin.log.of("camera_buffer_full") and not twin.log.of("camera_busy")
        assert not [e for e in ends if any(e["steps_during"].values())]  # no frame blurred by motion
    assert plan.total_time_s == pytest.approx(simulated, rel=0.01)
    print(f"\nfilipA x filipA, {card} card: plan {plan.total_time_s:.1f} s, twin {simulated:.1f} s "
          f"({plan.total_time_s / simulated - 1:+.2%})")
