"""The conformance suite: every script in tests/conformance/ runs on the firmware ELF in
simavr and on the Python twin, and the two transcripts must match line for line
(busy keepalives aside, as they depend on timing). A few hand-checked lines per script
make sure the two do not merely agree on the same mistake."""

from __future__ import annotations

from pathlib import Path

import pytest

from btfrig_sim.conformance import Runner, transcript_text
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig

SCRIPTS = sorted((Path(__file__).parent / "conformance").glob("*.gcode"))

# Lines each transcript must contain, worked out from docs/firmware-protocol.md.
EXPECTED = {
    "moves": ["    X:10.0125 Y:0.0000 Z:0.0000 A:19.9969 Count X:89 Y:0 Z:0 A:2370",
              '    echo:Refused: Bad number for X: "abc"'],
    "shutter_light": ["    echo:Shutter:0 C38400 R2 G63 T2000,27830,390,1580,410,3580,400", "    echo:Light: on"],
    "homing": ["    X:-82.0125 Y:-82.0125 Z:0.0000 A:7.9988 Count X:-729 Y:-729 Z:0 A:948",
               "    Error:Homing failed: Y endstop not found"],
    "soft_limits": ["    echo:Refused: Out of travel: X 81 not in [-80, 80]",
                    "    echo:Refused: Out of travel: X 75 not in [-80, 70]"],
    "endstop_hit": ["    Error:Endstop hit: X", "    Error:Endstop hit: A"],
    "resend": ["    Error:checksum mismatch, Last Line: 1", "    Resend: 2",
               "    Error:Line Number is not Last Line Number+1, Last Line: 2"],
    "kill": ["    Error:Printer halted. kill() called!",
             "    Error:Printer stopped due to errors. Fix the error and use M999 to restart."],
    "uart_faults": ["    Error:checksum mismatch, Last Line: 2", "    Resend: 3"],
    # Damaged lines are refused and resent, duplicates answered and not rerun, the move
    # before an "M410" look-alike not stopped, lines in flight behind a damaged one answered.
    "noisy_link": ["    ok duplicate N1", "    Error:No Checksum with line number, Last Line: 3",
                   "    X:10.0125 Y:0.0000 Z:0.0000 A:0.0000 Count X:89 Y:0 Z:0 A:0",
                   "    ok duplicate N13", "    X:14.9625 Y:0.0000 Z:0.0000 A:0.0000 Count X:133 Y:0 Z:0 A:0"],
    # Lines that do not parse asked again, the CRC-32 catching a garble the XOR misses,
    # M84's untrusted axes.
    "garbled": ['    echo:Not understood, asking again: "G1 X1 A1!"', '    echo:Unknown command: "M9999"',
                "    Error:checksum mismatch, Last Line: 6",
                "    X:4.0500 Y:0.0000 Z:0.0000 A:11.0025 Count X:36 Y:0 Z:0 A:1304",
                "    echo:Refused: Motor off: home X first",
                "    echo:Motors off, home first: Y Z A"],
    "settings": ["    echo:M92 X8.888889 Y8.888889 Z8.888889 A118.518519", "    echo:Settings stored"],
}


def run(rig, script: Path) -> str:
    runner = Runner(rig)
    try:
        runner.run_script(script)
    finally:
        runner.close()
    return transcript_text(runner.transcript)


@pytest.mark.firmware
@pytest.mark.parametrize("script", SCRIPTS, ids=[s.stem for s in SCRIPTS])
def test_firmware_and_twin_answer_alike(script: Path, firmware_elf: Path) -> None:
    with SimavrRig(firmware_elf) as sim:
        on_firmware = run(sim, script)
    with TwinRig() as twin:
        on_twin = run(twin, script)
    assert "<no reply>" not in on_firmware, on_firmware
    assert on_twin.splitlines() == on_firmware.splitlines()
    for line in EXPECTED[script.stem]:
        assert line in on_firmware.splitlines(), f"{script.name}: missing {line!r}"


def test_every_script_has_hand_checked_lines() -> None:
    assert {s.stem for s in SCRIPTS} == set(EXPECTED)


@pytest.mark.parametrize("side", ["twin", pytest.param("firmware", marks=pytest.mark.firmware)])
def test_a_reply_late_by_the_wall_clock_is_waited_for_on_the_rigs_clock(side: str, request) -> None:
    """On a loaded machine the simulator may not run at all for a while (here: frozen for
    1.5 s of wall time). The runner waits on the rig's simulated clock, so a reply that
    is late only by the wall clock is still this line's, not `<no reply>` (and then the
    next line's), as wall-clock waits made scripts fail on the ELF under load."""
    board = TwinRig() if side == "twin" else SimavrRig(request.getfixturevalue("firmware_elf"))
    with board:
        runner = Runner(board, reply_timeout_s=0.5)
        try:
            board.freeze(1.5)
            runner.run_line("M115")
            runner.run_line("M105")
        finally:
            runner.close()
    m115, m105 = runner.transcript
    assert m115.replies[0].startswith("FIRMWARE_NAME:btfrig") and m115.replies[-1] == "ok"
    assert m105.replies == ["ok T:0"]
