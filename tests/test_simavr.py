"""The simavr harness around the real firmware ELF: pins to motors, switches, the IR
shutter and the light, the pty, faults and the event log."""

from __future__ import annotations

import subprocess
import time
from pathlib import Path

import pytest

from btfrig.link.line_protocol import LinkError
from btfrig.link.riglink import RigLink
from btfrig_sim.rigmodel import ML_L3_US
from btfrig_sim.simavr import HARNESS, SimavrRig

pytestmark = pytest.mark.firmware

A_POWER_UP = 7111  # the light arm stands at 60 degrees when the board powers up


@pytest.fixture
def sim(firmware_elf: Path):
    with SimavrRig(firmware_elf) as rig:
        yield rig


def test_boots_on_a_pty_and_resets_when_the_host_opens_it(sim) -> None:
    assert sim.path.startswith("/dev/pts/")
    with RigLink(sim.path) as link:
        assert link.boot_lines[:2] == ["start", "echo:External Reset"]
        assert link.send("M115").lines[0].startswith("FIRMWARE_NAME:btfrig")
    sim.sync()  # the reset events are read on their own thread
    causes = [e["cause"] for e in sim.log.of("reset")]
    assert causes[:2] == ["power-up", "dtr"]


def test_step_pulses_move_the_motors_as_the_counts_say(sim) -> None:
    with RigLink(sim.path) as link:
        link.send("G1 X10 Y-5 Z20 A20")
        link.send("M400")
        counts = link.counts()
    assert counts == {"S1": 89, "S2": -44, "S3": 178, "S4": 2370}
    assert sim.motor_steps() == {"X": 89, "Y": -44, "Z": 178, "A": A_POWER_UP + 2370}
    status = sim.status()
    assert all(a["short_pulses"] == 0 for a in status["axes"].values())  # A4988: >= 1 us phases
    sim.log.wait_for(lambda e: e["ev"] == "idle")  # the end of the motion is logged


def test_the_ir_led_sends_an_ml_l3_frame_pair_per_shutter(sim) -> None:
    with RigLink(sim.path) as link:
        assert link.send("M240 P50").lines == ["echo:Shutter:1"]
    sim.sync()  # the log is read on its own thread: wait for what the harness has emitted
    shots, repeats = sim.log.of("shutter"), sim.log.of("ir_frame")
    assert len(shots) == 1 and len(repeats) == 1
    for frame in shots + repeats:
        assert len(frame["durations_us"]) == len(ML_L3_US)
        assert max(abs(e) for e in frame["errors_us"]) <= 30  # the carrier's half-period quantises edges
        assert abs(frame["carrier_hz"] - 38400) / 38400 < 0.01
    gap = repeats[0]["t"] - shots[0]["t"]
    assert gap == pytest.approx(0.063 + sum(ML_L3_US) / 1e6, abs=0.002)


def test_the_light_mosfet_switches(sim) -> None:
    with RigLink(sim.path) as link:
        link.send("M355 S1")
        link.send("M355 S0")
    sim.sync()  # the events reach the log on the reader thread, after the `ok` may have
    assert [e["on"] for e in sim.log.of("light")] == [True, False]


@pytest.mark.parametrize("kind", ["simavr", "twin"])
def test_sync_waits_for_every_event_emitted_before_the_reply(kind: str, firmware_elf: Path) -> None:
    """Without sync() the light events of the last commands are often still in flight."""
    from btfrig_sim.twin.rig import TwinRig

    with (SimavrRig(firmware_elf) if kind == "simavr" else TwinRig()) as rig:
        with RigLink(rig.path) as link:
            for i in range(10):
                start = rig.log.mark()
                link.send("M355 S1")
                link.send("M355 S0")
                t = rig.sync()
                assert [e["on"] for e in rig.log.of("light", start)] == [True, False], i
                assert rig.log.of("light")[-1]["t"] <= t


def test_a_stalled_motor_drops_steps_the_firmware_cannot_see(sim) -> None:
    sim.stall("X", 0.5)
    with RigLink(sim.path) as link:
        link.send("G1 X20")
        link.send("M400")
        assert link.counts()["S1"] == 178
    assert sim.motor_steps()["X"] == 89
    assert sim.status()["axes"]["X"]["dropped"] == 89


def test_a_switch_stuck_closed_reads_triggered_and_stops_a_move(sim) -> None:
    sim.endstop("x_max", "closed")
    with RigLink(sim.path) as link:
        assert "x_max: TRIGGERED" in link.send("M119").lines
        link.send("G1 X5")
        assert link.send("M400").lines == ["Error:Endstop hit: X"]


def test_corrupted_uart_bytes_are_resent_by_the_host(sim) -> None:
    with RigLink(sim.path) as link:
        sim.uart_fault("corrupt", 0.01)
        resends = sum(link.send(f"G1 X{i % 7} A{30 + i % 5}", check=True).resends for i in range(40))
        sim.uart_fault("corrupt", 0.0)
        link.send("M400")
        assert link.counts() == {"S1": 36, "S2": 0, "S3": 0, "S4": 4030}
    assert resends > 0
    assert sim.log.of("uart_fault")


def test_a_board_reset_is_seen_by_the_host(sim) -> None:
    with RigLink(sim.path) as link:
        link.send("G1 X10")
        link.send("M400")
        resets = link.resets
        sim.reset()
        # Seen either way: the boot banner during the next line (an error), or, when it
        # comes before that line is sent, at the send itself (the link counts a reset).
        try:
            link.send("G4 P10")
        except LinkError as exc:
            assert "reset while running" in str(exc)
        else:
            assert link.resets == resets + 1
    with RigLink(sim.path) as link:  # the counts start over, the motor stayed where it was
        assert link.counts()["S1"] == 0
    assert sim.motor_steps()["X"] == 89


def test_realtime_mode_never_runs_ahead_of_the_wall_clock(firmware_elf: Path) -> None:
    with SimavrRig(firmware_elf, realtime=True) as rig:
        start = time.monotonic()
        time.sleep(0.5)
        t = rig.sim_time()
        assert t <= (time.monotonic() - start) + 0.1
        assert t > 0.05


def test_the_harness_exits_cleanly_with_a_summary(firmware_elf: Path) -> None:
    rig = SimavrRig(firmware_elf)
    summary = rig.stop()
    assert summary is not None and summary["ev"] == "exit"
    assert set(summary["axes"]) == {"X", "Y", "Z", "A"}


def test_bad_settings_are_named(tmp_path: Path, firmware_elf: Path) -> None:
    config = tmp_path / "rig.conf"
    config.write_text("axis.X.step_pin=F0\nthis line has no equals sign\n")
    done = subprocess.run([str(HARNESS), "--config", str(config), str(firmware_elf)], capture_output=True,
                          text=True, timeout=10, stdin=subprocess.DEVNULL)
    assert done.returncode == 2
    assert f"{config}:2: expected key=value" in done.stderr
    done = subprocess.run([str(HARNESS), "--set", "axis.X.step_pin=Q9", str(firmware_elf)], capture_output=True,
                          text=True, timeout=10, stdin=subprocess.DEVNULL)
    assert done.returncode == 2 and "axis.X.step_pin" in done.stderr


def test_the_twin_keeps_the_firmwares_time(firmware_elf: Path) -> None:
    """Same moves, same simulated duration: the twin's trapezoids are the firmware's."""
    from btfrig_sim.twin.rig import TwinRig

    def shutter_time(rig) -> float:
        with RigLink(rig.path) as link:
            for line in ("G1 X-40 Y30 A90", "G1 Z200", "G28 X", "M240 P100"):
                link.send(line, check=True)
        rig.sync()
        reset = [e for e in rig.log.of("reset") if e["cause"] == "dtr"][-1]
        return rig.log.wait_for(lambda e: e["ev"] == "shutter")["t"] - reset["t"]

    with SimavrRig(firmware_elf) as sim:
        on_firmware = shutter_time(sim)
    with TwinRig() as twin:
        on_twin = shutter_time(twin)
    assert on_twin == pytest.approx(on_firmware, rel=0.02, abs=0.05)


def test_bouncing_switches_still_home_to_the_same_step(firmware_elf: Path) -> None:
    with SimavrRig(firmware_elf, bounce_us=300) as rig:
        with RigLink(rig.path) as link:
            link.send("M203 X160", check=True)
            link.send("G28 X", check=True)
            assert link.counts()["S1"] == -729
        rig.sync()
        flips = [e for e in rig.log.of("endstop") if e["switch"] == "x_min"]
    assert len(flips) >= 3  # closed on the approach, open on the back-off, closed again


def test_dropped_uart_bytes_are_recovered_by_the_host(sim) -> None:
    with RigLink(sim.path) as link:
        sim.uart_fault("drop", 0.01)
        for i in range(30):
            link.send(f"G1 X{i % 6} Y{i % 4}", check=True)
        sim.uart_fault("drop", 0.0)
        link.send("M400")
        assert link.counts() == {"S1": 44, "S2": 9, "S3": 0, "S4": 0}
    assert [e for e in sim.log.of("uart_fault") if e["kind"] == "drop"]
