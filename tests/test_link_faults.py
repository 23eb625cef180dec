"""Protocol faults on the running rigs (firmware ELF in simavr and the twin on a pty):
an endless dwell that stays bounded and yields to M112 at once, and the light switched
right around the shutter without a spurious IR pulse (docs/firmware-protocol.md)."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from btfrig.link.riglink import RigLink
from btfrig_sim.conformance import RawPort
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig


def _lines_until(port: RawPort, stop: str, timeout_s: float) -> list[str]:
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = port.readline(max(0.0, deadline - time.monotonic()))
        if line is None:
            break
        lines.append(line)
        if line.startswith(stop):
            return lines
    raise AssertionError(f"no {stop!r} within {timeout_s} s; got {lines[-5:]}")


def _dwell_then_kill(path: str) -> tuple[list[str], float]:
    port = RawPort(path)
    try:
        _lines_until(port, "echo:btfrig firmware", 20)
        port.write("G4 P4294967295\n")  # 49.7 days
        busy = _lines_until(port, "echo:busy:", 60)
        sent = time.monotonic()
        port.write("M112\n")
        after = _lines_until(port, "ok", 20)  # the dwell gives up and answers its ok
        took = time.monotonic() - sent
        after += _lines_until(port, "ok", 20)  # then M112's own ok
        return busy + after, took
    finally:
        port.close()


def test_an_endless_dwell_stays_bounded_and_m112_stops_it_at_once_on_the_twin() -> None:
    with TwinRig() as twin:
        lines, took = _dwell_then_kill(twin.path)
    busy = [ln for ln in lines if ln.startswith("echo:busy:")]
    # At most the twin's lead over the wall clock (60 s) in keepalives, not 2 million.
    assert 1 <= len(busy) <= 40
    assert "Error:Printer halted. kill() called!" in lines
    assert lines[-2:] == ["ok", "ok"]
    assert took < 5.0


@pytest.mark.firmware
def test_an_endless_dwell_stays_bounded_and_m112_stops_it_at_once_on_the_firmware(firmware_elf: Path) -> None:
    with SimavrRig(firmware_elf) as sim:
        lines, took = _dwell_then_kill(sim.path)
    assert "Error:Printer halted. kill() called!" in lines
    assert lines[-2:] == ["ok", "ok"]
    assert took < 10.0  # simulated time runs faster than the wall clock, even under load


@pytest.mark.firmware
def test_the_light_switched_around_the_shutter_never_pulses_the_ir_led(firmware_elf: Path) -> None:
    # The light (PH6) and the IR LED (PH3) share PORTH; a non-atomic read-modify-write of
    # PORTH put 4-23 us pulses on the IR pin in 5 of 9 tries (issue 9).
    rounds = 12
    with SimavrRig(firmware_elf) as sim:
        with RigLink(sim.path) as link:
            for _ in range(rounds):
                for line in ("M355 S1", "M240", "M355 S0", "M240 P1"):
                    assert link.send(line).errors == [], line
        sim.shutters()  # the harness has logged every event before its status line
        assert sim.log.of("ir_invalid") == []
        assert len(sim.log.of("shutter")) == 2 * rounds
        assert len(sim.log.of("ir_frame")) == 2 * rounds
        assert [e["on"] for e in sim.log.of("light")] == [True, False] * rounds


def test_after_m84_the_client_refuses_to_trust_the_counts_until_homed(rig_path: Path) -> None:
    """OctoPrint's default cancel script sends M84: the arms lose their holding torque,
    the firmware then refuses moves until homed and says so in M114, and the client
    stops a run that starts without homing, naming the joints (issue 17)."""
    from btfrig.link.line_protocol import LinkError
    from btfrig.link.rigclient import RigClient
    from btfrig.rig import load_rig
    from btfrig_sim.twin import FirmwareTwin
    from btfrig_sim.twin.transport import TwinPort

    rig = load_rig(rig_path)
    client = RigClient(RigLink(TwinPort(FirmwareTwin())).connect(), rig)
    assert client.counts() and client.motors_off == []
    client.link.send("M84")
    client.counts()
    assert sorted(client.motors_off) == ["S1", "S2", "S3", "S4"]
    with pytest.raises(LinkError, match=r"S1, S2, S3, S4 were switched off \(M18/M84\)"):
        client.run_gcode(["G1 X1 Y1"])
    assert "Motor off: home X first" in client.link.send("G1 X1").refusals[0]
