"""The twin as a rig: motion, homing, end-stops, faults and timing, driven through RigLink."""

from __future__ import annotations

import pytest

from btfrig.link.riglink import RigLink
from btfrig_sim.twin import FirmwareTwin
from btfrig_sim.twin.transport import TwinPort

X_MAX_STEPS = 729  # ceil(82 deg * 80/9 steps/deg): where the x_max switch closes


@pytest.fixture
def rig() -> tuple[FirmwareTwin, RigLink]:
    fw = FirmwareTwin()
    return fw, RigLink(TwinPort(fw)).connect()


def test_boot_banner_and_line_numbers(rig) -> None:
    fw, link = rig
    assert link.boot_lines == ["start", "echo:External Reset", "echo:btfrig firmware 0.1.0; rig defaults azari2017"]
    # Lines 0-2 went at connect: M110 N0, M115 (Cap:LINE_CRC32), M110 N2 with a CRC-32.
    assert link.crc and link.send("M114").line_number == 3


def test_a_move_lands_on_the_exact_step(rig) -> None:
    fw, link = rig
    link.send("G1 X10 A20.000001")
    link.send("M400")
    assert link.counts() == {"S1": 89, "S2": 0, "S3": 0, "S4": 2370}
    # The motors moved as far as the counts say, from where they stood at power-up.
    assert [m.position for m in fw.motors] == [89, 0, 0, 7111 + 2370]


def test_coordinated_moves_start_and_end_together(rig) -> None:
    fw, link = rig
    link.send("G1 X40 A40")
    block = fw.blocks[0]
    half = (block.t_start + block.t_end) / 2
    x, _, _, a = block.counts_at(half)
    assert abs(x / 355 - a / 4741) < 0.01  # both halfway at the same moment


def test_homing_sets_the_switch_coordinates(rig) -> None:
    fw, link = rig
    reply = link.send("G28")
    assert reply.lines == ["echo:Z has no endstop, not homed"]
    assert reply.busy >= 1  # homing takes seconds of simulated time
    assert link.counts() == {"S1": -729, "S2": -729, "S3": 0, "S4": 948}
    assert fw.motors[0].position == -729  # closed exactly at floor(-82 * 80/9)


def test_an_end_stop_hit_stops_on_the_crossing_step(rig) -> None:
    fw, link = rig
    link.send("M211 S0")
    link.send("G1 X85 Y10")
    reply = link.send("M400")
    assert reply.lines == ["Error:Endstop hit: X"]
    counts = link.counts()
    assert counts["S1"] == X_MAX_STEPS
    assert 0 < counts["S2"] < 89  # Y stopped part-way with X
    assert link.send("G1 X0").lines == ["Error:Printer stopped due to errors. Fix the error and use M999 to restart."]


def test_a_stalled_axis_loses_steps_the_counts_do_not_see(rig) -> None:
    fw, link = rig
    fw.set_stall("X", 0.25)
    link.send("G1 X40")
    link.send("M400")
    assert link.counts()["S1"] == 356
    assert fw.motors[0].position == 356 - 89
    assert fw.motors[0].steps_dropped == 89


def test_a_switch_stuck_open_fails_homing(rig) -> None:
    fw, link = rig
    fw.set_endstop("x_min", "open")
    assert link.send("G28 X").lines == ["Error:Homing failed: X endstop not found"]
    assert fw.stopped


def test_busy_keepalive_every_two_simulated_seconds(rig) -> None:
    fw, link = rig
    t0 = fw.time
    reply = link.send("G4 P5000")
    assert reply.busy == 2
    assert fw.time - t0 == pytest.approx(5.0)


def test_shutter_events_carry_the_time_table(rig) -> None:
    fw, link = rig
    assert link.send("M240 P500").lines == ["echo:Shutter:1"]
    shots = [e for e in fw.events if e["ev"] == "shutter"]
    assert len(shots) == 1 and shots[0]["durations_us"] == [2000, 27830, 390, 1580, 410, 3580, 400]
    assert [e["ev"] for e in fw.events].count("ir_frame") == 1  # the repeat


def test_corrupted_bytes_are_recovered_by_resends(rig) -> None:
    fw, link = rig
    fw.corrupt_rate = 0.005
    resends = 0
    for i in range(200):
        reply = link.send(f"G1 X{i % 20} A{30 + i % 7}")
        resends += reply.resends
    link.send("M400")
    fw.corrupt_rate = 0.0
    assert resends > 0
    assert link.counts() == {"S1": 169, "S2": 0, "S3": 0, "S4": 3911}


def test_reset_keeps_the_motors_where_they_are(rig) -> None:
    fw, link = rig
    link.send("G1 X10")
    link.send("M400")
    fw.reset("external")
    link2 = RigLink(TwinPort(fw, reset_on_open=False)).connect()
    assert link2.counts()["S1"] == 0
    assert fw.motors[0].position == 89


def test_power_up_positions_follow_the_hosts_rounding_rule(rig_path, tmp_path) -> None:
    """A half step rounds away from zero (joint_steps), not to even as round() would."""
    import yaml

    from btfrig.planning.joint_steps import angle_to_steps
    from btfrig.rig import load_rig
    from btfrig_sim.rigmodel import power_up_steps, rig_model

    data = yaml.safe_load(rig_path.read_text())
    data["joints"]["S4"]["gear"] = {"driven_teeth": 3, "pinion_teeth": 128}  # 60 deg = 12.5 steps
    path = tmp_path / "half-step.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    rig = load_rig(path)
    assert power_up_steps(rig_model(rig))["A"] == angle_to_steps(rig.joints["S4"], 60) == 13
