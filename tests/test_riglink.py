"""RigLink, the host's Marlin-dialect client: framing, resends, keepalives, and errors
that name the command, its line number and the port."""

from __future__ import annotations

import os
import threading
import time
import tty

import pytest

from btfrig.link.line_protocol import (FirmwareError, LineNoise, LinkError, LinkTimeout, checksum, joint_counts,
                                       numbered, parse_counts)
from btfrig.link.riglink import RigLink
from btfrig_sim.ptywatch import OpenWatcher
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin import FirmwareTwin
from btfrig_sim.twin.rig import TwinRig
from btfrig_sim.twin.transport import TwinPort


class ScriptedBoard:
    """A peer on a real pty that prints the boot banner, answers M110 and M115 (a board
    that offers no capabilities), and then gives each later line the reply the test
    scripted (None: stay silent)."""

    def __init__(self, replies: list[str | None]) -> None:
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        os.close(slave)
        self.replies = list(replies)
        self.received: list[str] = []
        self._closed = False
        self._opens = OpenWatcher(self.path)
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        # Like a Mega's bootloader: speak only a while after the host opened the port
        # (pyserial flushes its input right after opening).
        while not self._opens.opened():
            time.sleep(0.01)
        time.sleep(0.1)
        os.write(self.master, b"start\necho:Power-up\n")
        buf = b""
        while not self._closed:
            try:
                data = os.read(self.master, 1024)
            except OSError:  # EIO until the host has opened the slave
                time.sleep(0.01)
                continue
            buf += data
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                if not line.strip():
                    continue
                self.received.append(line.decode().strip("\r"))
                if b"M110" in line or b"M115" in line:
                    os.write(self.master, b"ok\n")
                elif self.replies:
                    reply = self.replies.pop(0)
                    if reply is not None:
                        os.write(self.master, reply.encode())

    def close(self) -> None:
        self._closed = True
        self._thread.join(timeout=2)
        os.close(self.master)
        self._opens.close()


def test_numbered_lines_carry_marlins_checksum() -> None:
    assert numbered(0, "M110 N0") == "N0 M110 N0*125"


def test_connect_numbers_from_m110_and_collects_the_banner() -> None:
    board = ScriptedBoard(["X:0 Count X:5 Y:-2\nok\n"])
    with RigLink(board.path, crc=False) as link:
        assert link.boot_lines == ["start", "echo:Power-up"]
        assert link.counts() == {"S1": 5, "S2": -2}
    assert board.received == ["N0 M110 N0*125", "N1 M114*38"]
    board.close()


def test_busy_keepalives_keep_a_long_command_alive() -> None:
    board = ScriptedBoard(["echo:busy: processing\necho:busy: processing\nok\n"])
    with RigLink(board.path, crc=False, timeout_s=5) as link:
        reply = link.send("G28")
    assert reply.busy == 2 and reply.lines == []
    board.close()


def test_silence_raises_a_timeout_naming_command_line_and_port() -> None:
    board = ScriptedBoard([None])
    with RigLink(board.path, crc=False, timeout_s=1.0, resend_after_s=0.3) as link:
        with pytest.raises(LinkTimeout, match=rf"'M400' \(line 1\).*{board.path}"):
            link.send("M400")
    # Each silence resent the whole line (a lost line is not brought back by a newline).
    assert board.received.count("N1 M400*38") >= 2, board.received
    board.close()


def test_a_board_reset_mid_command_is_an_error_not_a_hang() -> None:
    board = ScriptedBoard(["start\n"])
    with RigLink(board.path, crc=False) as link:
        with pytest.raises(LinkError, match=r"reset while running 'G1 X10' \(line 1\)"):
            link.send("G1 X10")
    board.close()


def test_resends_are_bounded() -> None:
    garbled = "Error:checksum mismatch, Last Line: 0\nResend: 1\nok\n"
    board = ScriptedBoard([garbled] * 10)
    with RigLink(board.path, crc=False, max_resends=3) as link:
        with pytest.raises(LineNoise, match=r"line 1 \('M114'\) still garbled after 3 resends"):
            link.send("M114")
    assert board.received.count("N1 M114*38") == 4
    board.close()


def test_no_start_from_a_dead_port_is_a_clear_error() -> None:
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    os.close(slave)
    with pytest.raises(LinkTimeout, match="no reply to 'M110 N0'"):
        RigLink(path, hello_after_s=0.3, timeout_s=0.8).connect()
    os.close(master)


def test_missing_port_is_named() -> None:
    with pytest.raises(LinkError, match="/dev/no-such-port"):
        RigLink("/dev/no-such-port").connect()


def test_check_raises_firmware_errors_with_the_line() -> None:
    link = RigLink(TwinPort(FirmwareTwin())).connect()  # lines 0-2: M110, M115, M110 with a CRC
    with pytest.raises(FirmwareError, match=r"line 3 \('G1 X500'\): echo:Refused: Out of travel: X 500 not in \[-80, 80\]"):
        link.send("G1 X500", check=True)


class Garbles(TwinPort):
    """Turns `text` into `into` in the first `times` lines that carry it, checksum left
    as it was: two flips of one bit (`M240 P0` -> `M260 P2`, bit 1 of two bytes) keep the
    XOR, so only what the text says can give the damage away."""

    def __init__(self, twin: FirmwareTwin, text: bytes, into: bytes, times: int = 1) -> None:
        super().__init__(twin)
        self.text, self.into, self.left = text, into, times

    def write(self, data: bytes) -> int:
        if self.left and self.text in data:
            self.left -= 1
            data = data.replace(self.text, self.into)
        return super().write(data)


def shutters(link: RigLink) -> int:
    return int(link.send("M241", check=True).value("echo:Shutter:").split()[0])


def test_a_line_garbled_into_an_unknown_command_is_asked_for_again_by_the_firmware_and_runs_once() -> None:
    port = Garbles(FirmwareTwin(), b"M240 P0", b"M260 P2")
    link = RigLink(port, crc=False).connect()
    before = shutters(link)
    reply = link.send("M240 P0", check=True)  # no FirmwareError: the copy asked for ran
    assert port.left == 0 and reply.resends == 1 and not reply.errors
    assert shutters(link) == before + 1  # one shot, not none and not two


@pytest.mark.parametrize("command, text, into", [
    ("M240 P0", b"M240 P0", b"M260 P2"),                        # echo:Unknown command: "M260 P2"
    ("G1 X0.5 A44.997188", b"A44.997188", b"A44.)97!88"),       # echo:Refused: Bad number for A
    ("G1 X0.5 A20", b"X0.5 A20", b"x0.5 a20"),                  # echo:Refused: Bad word: "x0.5"
])
def test_a_refusal_quoting_other_bytes_than_sent_is_damage_in_transit_and_the_line_goes_again(
        command, text, into) -> None:
    """The same garble twice (so the firmware's second look refuses it, as the host's own
    bytes): the host knows what it sent, so a refusal that quotes other bytes is damage
    in transit, and the line goes again as a new line (counted in stats['garbled'])."""
    assert checksum(text.decode()) == checksum(into.decode())  # the XOR cannot see it
    port = Garbles(FirmwareTwin(), text, into, times=2)
    link = RigLink(port, crc=False).connect()
    before = shutters(link)
    reply = link.send(command, check=True)
    assert port.left == 0 and link.stats["garbled"] == 1 and not reply.errors
    if command.startswith("M240"):
        assert shutters(link) == before + 1
    else:
        link.send("M400")
        assert link.counts()["S1"] == 4  # X0.5 is 4.44 steps: the move ran, once, as sent


def test_with_the_crc_a_garble_that_still_parses_is_caught_before_it_moves() -> None:
    """`X15 A25` arriving as `X11 A21` (two flips of bit 2) keeps the XOR and still
    parses: with the XOR the wrong move runs; with the CRC-32 the host asks for at
    connect, the firmware takes the line for damaged and the copy runs."""
    for crc, x_steps in ((False, 98), (True, 133)):  # 11 or 15 degrees at 80/9 steps per degree
        port = Garbles(FirmwareTwin(), b"X15 A25", b"X11 A21")
        link = RigLink(port, crc=crc).connect()
        assert link.crc is crc
        link.send("G1 X15 A25", check=True)
        link.send("M400")
        assert port.left == 0
        assert link.counts()["S1"] == x_steps


def test_a_move_that_dies_on_an_end_stop_raises_on_the_wait() -> None:
    link = RigLink(TwinPort(FirmwareTwin())).connect()
    link.send("M211 S0")
    link.send("G1 X90")
    with pytest.raises(FirmwareError, match=r"'M400'\): Error:Endstop hit: X"):
        link.send("M400", check=True)


def test_dropped_bytes_are_recovered_over_a_pty() -> None:
    with TwinRig() as twin:
        with RigLink(twin.path, resend_after_s=0.5) as link:
            twin.uart_fault("drop", 0.01)
            for i in range(60):
                link.send(f"G1 X{i % 9} Y{i % 5}")
            twin.uart_fault("drop", 0.0)
            link.send("M400")
            assert link.counts() == {"S1": 44, "S2": 36, "S3": 0, "S4": 0}
        assert any(e["ev"] == "uart_fault" for e in twin.events)


def test_parse_counts_rejects_a_line_without_counts() -> None:
    with pytest.raises(LinkError, match="no Count part"):
        parse_counts("X:0 Y:0")


def test_joint_counts_names_the_axis_a_count_line_lacks() -> None:
    letters = {"S1": "X", "S2": "Y", "S3": "Z", "S4": "A"}
    whole = "X:0.00 Y:0.00 Z:0.00 E:0.00 Count X:10 Y:-3 Z:7 A:0"
    assert joint_counts(whole, letters) == {"S1": 10, "S2": -3, "S3": 7, "S4": 0}
    with pytest.raises(LinkError, match=r"lacks the count of Z \(S3\)"):
        joint_counts("X:0.00 Count X:10 Y:-3 A:0", letters)


def test_a_port_that_goes_away_mid_command_is_a_clear_error() -> None:
    twin = TwinRig()
    link = RigLink(twin.path).connect()
    twin.stop()  # the rig's end of the line is gone
    with pytest.raises(LinkError, match=rf"serial link {twin.path} lost"):
        link.send("M400", timeout_s=3)
    link.close()


def test_unprompted_lines_reach_listeners_as_they_arrive() -> None:
    """The reader thread hands over an end-stop report while no command is in flight."""
    seen: list[tuple[str, str]] = []
    got = threading.Event()

    def listener(kind: str, line: str) -> None:
        seen.append((kind, line))
        if kind == "endstop":
            got.set()

    with TwinRig() as twin, RigLink(twin.path) as link:
        link.add_listener(listener)
        link.send("M211 S0", check=True)
        link.send("G1 X90", check=True)  # answered once planned; the switch closes later
        assert got.wait(30), seen
        assert ("endstop", "Error:Endstop hit: X") in seen
        assert link.poll()[-1] == "Error:Endstop hit: X"  # and kept for the caller


def test_a_board_reset_between_commands_is_seen_and_renumbered() -> None:
    resets = threading.Event()
    with TwinRig() as twin, RigLink(twin.path) as link:
        link.add_listener(lambda kind, line: kind == "reset" and resets.set())
        for _ in range(3):
            link.send("M114")
        twin.reset()  # the watchdog, a brown-out: the banner comes unasked
        assert resets.wait(10)
        assert link.send("M115").lines[0].startswith("FIRMWARE_NAME:btfrig")  # renumbered from 0
        assert link.resets == 1 and link.boot_lines[0] == "start"


def test_a_lost_port_fails_the_command_and_the_next_one_reconnects(tmp_path) -> None:
    """A USB port that goes away comes back under the same name (here: a symlink)."""
    port = tmp_path / "ttyACM0"
    first = TwinRig()
    port.symlink_to(first.path)
    link = RigLink(str(port), reconnect_s=5).connect()
    link.send("G1 X5", check=True)
    first.stop()
    with pytest.raises(LinkError, match="lost"):
        link.send("M400", timeout_s=5)
    with TwinRig() as second:
        port.unlink()
        port.symlink_to(second.path)
        assert link.counts() == {"S1": 0, "S2": 0, "S3": 0, "S4": 0}  # a fresh board
        assert link.resets == 1
    link.close()


def test_a_late_answer_to_an_older_copy_is_not_taken_for_this_line() -> None:
    """The old desync: `Resend: r` below the line in flight made the host resend r..n and
    take the first ok for n's. Now the stale answer is ignored and n gets its own reply."""
    stale = "Error:checksum mismatch, Last Line: 0\nResend: 1\nok\nX:0 Count X:7 Y:0\nok\n"
    board = ScriptedBoard(["ok\n", stale])
    with RigLink(board.path, crc=False) as link:
        link.send("G1 X1")
        assert link.counts() == {"S1": 7, "S2": 0}
    assert board.received[-1] == "N2 M114*37"  # nothing resent from line 1
    board.close()


class _FreezeAt(list):
    """A link trace that freezes the board (it neither reads nor answers) for wall_s at
    its first entry starting with `prefix`: a firmware in a simavr starved of CPU. The
    trace records a line the host sends ("> ...") just before writing it, and a line
    it reads ("< ...") as the host takes it."""

    def __init__(self, board, prefix: str, wall_s: float) -> None:
        super().__init__()
        self.board, self.prefix, self.wall_s, self.fired = board, prefix, wall_s, False

    def append(self, item: str) -> None:
        super().append(item)
        if not self.fired and item.startswith(self.prefix):
            self.fired = True
            self.board.freeze(self.wall_s)



@pytest.mark.parametrize("side", ["twin", pytest.param("firmware", marks=pytest.mark.firmware)])
def test_copies_of_m110_sent_after_a_silence_do_not_shift_the_replies(side: str, request) -> None:
    """A board slow to answer `N0 M110 N0` (the firmware in a loaded simavr, just after
    its reset) gets copies of it after each silence. Each copy used to run again and
    answer a plain `ok`, which the host took for its next line's: every later reply then
    belonged to the line before (on the firmware: M115 answered by a bare ok, M114 by
    M115's report). The copies are duplicates now, answered `ok duplicate N0`."""
    board = TwinRig() if side == "twin" else SimavrRig(request.getfixturevalue("firmware_elf"))
    with board:
        link = RigLink(board.path, crc=False, resend_after_s=0.2)
        link.trace = _FreezeAt(board, "> N0 M110 N0", 0.9)
        with link:
            assert link.stats["silence_resends"] >= 2  # the copies did go out
            m115 = link.send("M115").lines  # on the old firmware: a copy's bare ok, no lines
            assert m115 and m115[0].startswith("FIRMWARE_NAME:btfrig"), m115
            assert set(link.counts()) == {"S1", "S2", "S3", "S4"}
            assert link.send("M503").lines[-1].startswith("echo:; rig ")
            assert link.send("M105").ok == "ok T:0"
        # Every copy was answered as a duplicate (drained between commands, or passed
        # over while the next line was in flight); no bare ok came that nobody asked for.
        assert "ok" not in link.unsolicited
        assert link.unsolicited.count("ok duplicate N0") + link.stats["stale"] >= link.stats["silence_resends"]


@pytest.mark.parametrize("side", ["twin", pytest.param("firmware", marks=pytest.mark.firmware)])
def test_a_g28_resent_while_it_runs_is_run_once_and_later_replies_stay_in_step(side: str, request) -> None:
    """The board freezes while G28 runs (the firmware in a loaded simavr): the host
    resends it after each silence; the copies wait in the ring and are answered `ok
    duplicate N<n>` after G28's own ok, so they arrive while the next lines are in
    flight. They are passed over there, and every later reply is its own line's: the
    counts after homing are the home switches'. (The twin runs G28 in no wall time, so
    only the firmware gets copies here.)"""
    board = TwinRig() if side == "twin" else SimavrRig(request.getfixturevalue("firmware_elf"))
    with board:
        # Homing at the rig file's speeds takes ~16 simulated seconds; a loaded machine may
        # stretch the 2 s between busy keepalives far beyond the default quiet timeout.
        link = RigLink(board.path, crc=False, resend_after_s=0.2, timeout_s=120)
        link.trace = _FreezeAt(board, "< echo:Z has no endstop", 0.9)  # G28's first line: it is running
        with link:
            home = link.send("G28", check=True)
            assert home.lines == ["echo:Z has no endstop, not homed"]
            assert link.send("G28 Z P", check=True).lines == []
            assert link.counts() == {"S1": -729, "S2": -729, "S3": 0, "S4": 948}
            assert link.send("M105").ok == "ok T:0"
        if side == "firmware":
            assert home.silence_resends >= 2
            # Each copy is answered as a duplicate, unless it was lost to a full receive
            # ring (more than 127 bytes of copies: the firmware says so, and the damaged
            # rest is a line error the next line's exchange passes over).
            answered = link.unsolicited.count(f"ok duplicate N{home.line_number}") + link.stats["stale"]
            assert 1 <= answered <= home.silence_resends
        assert "ok" not in link.unsolicited
