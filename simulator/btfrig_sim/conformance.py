"""Runs one G-code script against a simulated rig and records the reply to every line.

The conformance suite (tests/test_conformance.py) runs each script in
tests/conformance/ on the firmware in simavr and on the twin, and requires the two
transcripts to be identical. Busy keepalives are left out (they depend on timing).

Script format: one command per line, sent as written (no line number). Directives in
`;@` comments do what a plain line cannot:

    ;@ numbered N<n> <command>     send N<n> <command>*<correct checksum>
    ;@ badsum N<n> <command>       send it with a wrong checksum
    ;@ flip <i> N<n> <command>     send it with its correct checksum, then bit 0 of
                                   character i flipped (a bit damaged on the wire)
    ;@ burst ... ;@ end [<oks>]    send the lines between as one write (several in
                                   flight); replies are read until each has its ok (or
                                   until <oks> oks, when some are dropped unanswered)
    ;@ crc N<n> <command>          send N<n> <command>*<its CRC-32> (the stronger check)
    ;@ raw <text>                  send the text exactly (may omit the checksum)
    ;@ silent <text>               send the text exactly; it must get no reply at all
    ;@ fault <control command>     e.g. `fault endstop x_min closed`, `fault stall X 1`
    ;@ reset                       reset the board and read its banner
    ;@ timeout <s>                 wait at most s seconds for each reply from here on
    ;@ shutters                    record how many shutter events the rig has seen
    ;@ motors                      record the physical motor positions

A `;` comment without `@` is ignored.

Every wait is on the rig's own clock (`sync()` gives its simulated time): a reply is
given up on once the simulated rig has run `;@ timeout` seconds without one, a
`silent` line once it has run `silent_wait_s`. On a loaded machine the firmware in
simavr runs slower than the wall clock, and a wall-clock wait would take a reply that
is merely late for none, then give it to the next line. A wall-clock cap
(`wall_cap_s`) still ends the wait should the simulator stop altogether.
"""

from __future__ import annotations

import os
import select
import time
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from btfrig.link.line_protocol import checksum


class Rig(Protocol):
    path: str

    def control(self, command: str) -> object: ...
    def sync(self) -> float: ...
    def shutters(self) -> int: ...
    def motor_steps(self) -> dict[str, int]: ...


@dataclass
class Step:
    sent: str
    replies: list[str] = field(default_factory=list)


class RawPort:
    """A bare pty client: writes exactly what it is given and reads lines."""

    def __init__(self, path: str) -> None:
        self.fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        self._buf = b""

    def write(self, text: str) -> None:
        data = text.encode("latin-1")
        while data:
            try:
                n = os.write(self.fd, data)
            except BlockingIOError:
                select.select([], [self.fd], [], 0.1)
                continue
            data = data[n:]

    def readline(self, timeout_s: float) -> str | None:
        """The next line, or None after timeout_s of wall time (0: only what has arrived)."""
        deadline = time.monotonic() + timeout_s
        while b"\n" not in self._buf:
            left = deadline - time.monotonic()
            r, _, _ = select.select([self.fd], [], [], max(left, 0.0))
            if r:
                try:
                    self._buf += os.read(self.fd, 4096)
                except BlockingIOError:
                    pass
            elif left <= 0:
                return None
        line, self._buf = self._buf.split(b"\n", 1)
        return line.decode("latin-1").rstrip("\r")

    def close(self) -> None:
        os.close(self.fd)


def _with_checksum(text: str, *, wrong: bool = False) -> str:
    cs = checksum(text)
    return f"{text}*{(cs + 1) % 256 if wrong else cs}"


class Runner:
    """Feeds a script to a rig over its pty and keeps the transcript."""

    def __init__(self, rig: Rig, *, reply_timeout_s: float = 20.0, silent_wait_s: float = 0.3,
                 banner_wait_s: float = 0.5, wall_cap_s: float = 600.0) -> None:
        self.rig = rig
        self.silent_wait_s = silent_wait_s  # these three in the rig's simulated seconds
        self.banner_wait_s = banner_wait_s
        self.timeout = reply_timeout_s
        self.wall_cap_s = wall_cap_s
        self.port = RawPort(rig.path)  # opening the port resets the board
        self.transcript: list[Step] = []
        self._burst: list[str] | None = None
        self.banner = self._read_banner()

    def _readline(self, sim_s: float) -> str | None:
        """The next line, or None once the rig's clock has run sim_s simulated seconds
        with none. The rig answers sync() only after its output up to then has left, so
        one last look after the deadline sees every line it printed in time."""
        line = self.port.readline(0.0)
        if line is not None:
            return line
        start = self.rig.sync()
        wall_end = time.monotonic() + self.wall_cap_s
        while True:
            line = self.port.readline(0.05)
            if line is not None:
                return line
            if self.rig.sync() - start >= sim_s or time.monotonic() > wall_end:
                return self.port.readline(0.0)

    def _read_banner(self) -> list[str]:
        lines: list[str] = []
        while True:
            line = self._readline(self.timeout if not lines else self.banner_wait_s)
            if line is None:
                return lines
            lines.append(line)
            if line.startswith("echo:btfrig firmware"):
                return lines

    def _exchange(self, text: str, *, oks: int = 1) -> Step:
        if self._burst is not None:
            self._burst.append(text)
            return Step(text)
        step = Step(text)
        self.port.write(text + "\n")
        while oks:
            line = self._readline(self.timeout)
            if line is None:
                step.replies.append("<no reply>")
                break
            if line.startswith("echo:busy:"):
                continue
            step.replies.append(line)
            if line.startswith("ok"):
                oks -= 1
        self.transcript.append(step)
        return step

    def run_line(self, line: str) -> None:
        stripped = line.strip()
        if stripped.startswith(";@"):
            self._directive(stripped[2:].strip())
            return
        command = stripped.split(";", 1)[0].strip()
        if command:
            self._exchange(command)

    def _directive(self, text: str) -> None:
        word, _, rest = text.partition(" ")
        if word == "numbered":
            self._exchange(_with_checksum(rest))
        elif word == "crc":
            self._exchange(f"{rest}*{zlib.crc32(rest.encode('ascii'))}")
        elif word == "badsum":
            self._exchange(_with_checksum(rest, wrong=True))
        elif word == "raw":
            self._exchange(rest)
        elif word == "flip":
            at, _, line = rest.partition(" ")
            text = _with_checksum(line)
            i = int(at)
            self._exchange(text[:i] + chr(ord(text[i]) ^ 1) + text[i + 1:])
        elif word == "burst":
            self._burst = []
        elif word == "end":
            # `;@ end <oks>` when lines of the burst are dropped unanswered (behind a line
            # error): that many oks are read; else one per line.
            lines, self._burst = self._burst or [], None
            self._exchange("\n".join(lines), oks=int(rest) if rest else len(lines))
        elif word == "silent":
            self.port.write(rest + "\n")
            extra = []
            while (line := self._readline(self.silent_wait_s)) is not None:
                extra.append(line)
            self.transcript.append(Step(f";@ silent {rest}", extra))
        elif word == "fault":
            self.rig.control(rest)
            self.transcript.append(Step(f";@ fault {rest}"))
        elif word == "reset":
            self.rig.control("reset")
            self.transcript.append(Step(";@ reset", self._read_banner()))
        elif word == "timeout":
            self.timeout = float(rest)
        elif word == "shutters":
            self.transcript.append(Step(";@ shutters", [str(self.rig.shutters())]))
        elif word == "motors":
            steps = self.rig.motor_steps()
            self.transcript.append(Step(";@ motors", [" ".join(f"{k}:{v}" for k, v in sorted(steps.items()))]))
        else:
            raise ValueError(f"unknown conformance directive ;@ {text}")

    def run_script(self, path: Path) -> list[Step]:
        for line in path.read_text().splitlines():
            self.run_line(line)
        return self.transcript

    def close(self) -> None:
        self.port.close()


def transcript_text(steps: list[Step]) -> str:
    out = []
    for s in steps:
        out.append(f">>> {s.sent}")
        out.extend(f"    {r}" for r in s.replies)
    return "\n".join(out)
