"""Marlin's serial line protocol as the firmware frames it: lines, comments, N and *.

Mirrors firmware/src/core/line_protocol.cpp: a line ends at '\\n' or '\\r', ';' starts a
comment, at most 96 characters are kept, and "N<n> ... *<cs>" is checked against the last
line number (M110 sets it): checksum first, then the number; one of the last four
accepted lines again (same number and checksum) is a duplicate (docs/firmware-protocol.md).
The check is the XOR, or a CRC-32 once a numbered M110 carried one; while a Resend is
asked for, valid lines numbered past it are answered without a second Resend.
"""

from __future__ import annotations

import enum
import re
import zlib
from dataclasses import dataclass, field

MAX_LINE = 96


class LineStatus(enum.Enum):
    EMPTY = "empty"
    COMMAND = "command"
    DUPLICATE = "duplicate"
    TOO_LONG = "Line too long"
    BAD_LINE_NUMBER = "Line Number is not Last Line Number+1"
    BAD_CHECKSUM = "checksum mismatch"
    NO_CHECKSUM = "No Checksum with line number"
    NO_LINE_NUMBER = "No Line Number with checksum"
    # A Resend is asked for and this line is numbered past it: the host sent it before it
    # saw the Resend. The line-number error and ok, without a second Resend.
    BEYOND_RESEND = "beyond resend"


class LineReader:
    """Collects bytes into lines as the firmware's receive loop does."""

    def __init__(self) -> None:
        self._buf: list[str] = []
        self._comment = False
        self._too_long = False

    def reset(self) -> None:
        self._buf.clear()
        self._comment = False
        self._too_long = False

    @property
    def partial(self) -> bool:
        """Some bytes of a line have come and its end has not."""
        return bool(self._buf) or self._comment or self._too_long

    def feed(self, c: str) -> tuple[str, bool] | None:
        """One character in; a finished (line, too_long) or None."""
        if c in "\n\r":
            line, too_long = "".join(self._buf), self._too_long
            self.reset()
            return line, too_long
        if self._comment or self._too_long or c == "\0":
            return None
        if c == ";":
            self._comment = True
            return None
        if len(self._buf) >= MAX_LINE:
            self._too_long = True
            return None
        self._buf.append(c)
        return None


def printable(text: str) -> str:
    """Received text as the firmware quotes it back: printable ASCII, '?' for any other
    byte (a garbled 0xAD is not UTF-8, and printcore's reader thread dies on it)."""
    return "".join(ch if " " <= ch < "\x7f" else "?" for ch in text)


def checksum(text: str) -> int:
    cs = 0
    for b in text.encode("latin-1"):
        cs ^= b
    return cs


def crc32(text: str) -> int:
    """The stronger check (IEEE 802.3 CRC-32, as zlib's) a host asks for with its M110."""
    return zlib.crc32(text.encode("latin-1"))


_INT = re.compile(r"-?[0-9]+")
_DIGITS = re.compile(r"[0-9]+")


def _read_int(s: str, pos: int) -> tuple[int, int] | None:
    m = _INT.match(s, pos)
    if not m:
        return None
    v = min(int(m.group().lstrip("-")), 2**31 - 1)
    return (-v if m.group().startswith("-") else v), m.end()


def _read_check(s: str) -> tuple[int, int] | None:
    """The check after '*': digits only, at most 10 (saturating at 2**32 - 1, as the C)."""
    m = _DIGITS.match(s)
    if not m or len(m.group()) > 10:
        return None
    return min(int(m.group()), 2**32 - 1), m.end()


def _strip_parens(s: str) -> str:
    out = []
    inside = False
    for ch in s:
        if inside:
            if ch == ")":
                inside = False
        elif ch == "(":
            inside = True
        else:
            out.append(ch)
    return "".join(out).strip(" \t")


def _is_digit(c: str) -> bool:
    """An ASCII digit, as the firmware's C test: str.isdigit() also takes '²' and '٣',
    which then fail to parse (a damaged byte on the wire crashed the twin)."""
    return len(c) == 1 and "0" <= c <= "9"


def _is_m110(cmd: str) -> bool:
    return cmd.startswith("M110") and not (len(cmd) > 4 and _is_digit(cmd[4]))


def _m110_number(cmd: str) -> int | None:
    i = cmd.find("N", 4)
    if i < 0:
        return None
    got = _read_int(cmd, i + 1)
    return got[0] if got else None


@dataclass
class LineState:
    last_n: int = 0
    # The checksums of the last four accepted numbered lines, by n & 3 (cleared by M110).
    recent: dict[int, int] = field(default_factory=dict)
    # (number, checksum) of the last accepted line if it was a numbered M110: a copy of
    # it is a duplicate, not run again (its plain ok would pass for the next line's).
    m110: tuple[int, int] | None = None
    # The check numbered lines carry: the XOR, or a CRC-32 once a numbered M110 carried one.
    crc: bool = False
    # A Resend is asked for: until line last + 1 or an M110 is accepted, valid lines
    # numbered past it are BEYOND_RESEND.
    resend_asked: bool = False


def take_back(state: LineState) -> None:
    """The line accepted last did not parse: its number is expected again, and a copy of it
    is no duplicate."""
    state.recent.pop(state.last_n & 3, None)
    state.last_n -= 1


def frame_line(line: str, too_long: bool, state: LineState) -> tuple[LineStatus, str]:
    """Checks one line's envelope; returns the status and the bare command."""
    p = len(line) - len(line.lstrip(" \t"))
    star = line.rfind("*")
    star = None if star < 0 else star
    if line[p : p + 1] == "N":
        # A numbered line whatever follows the N; a too-long one lost its checksum.
        if too_long:
            return LineStatus.BAD_CHECKSUM, ""
        if star is None:
            return LineStatus.NO_CHECKSUM, ""
        cs_text = line[star + 1 :].lstrip(" \t")
        got = _read_check(cs_text)
        if not got:
            return LineStatus.BAD_CHECKSUM, ""
        cs, after = got
        if cs_text[after:].strip(" \t"):
            return LineStatus.BAD_CHECKSUM, ""
        xor_ok = cs == checksum(line[:star])
        number = _read_int(line, p + 1)
        q = number[1] if number else p + 1
        # M110 is recognised by the first word after the number, comments and all.
        m110 = number is not None and _is_m110(line[q:star].lstrip(" \t"))
        # The CRC only where it can count, as the firmware computes it.
        crc_ok = (state.crc or m110) and cs == crc32(line[:star])
        if not ((xor_ok or crc_ok) if m110 else (crc_ok if state.crc else xor_ok)):
            return LineStatus.BAD_CHECKSUM, ""
        if number is None:
            return LineStatus.BAD_LINE_NUMBER, ""
        n = number[0]
        cs &= 0xFF  # the duplicate memory keeps the check's low byte, as the firmware
        if m110:
            if state.m110 == (n, cs):
                return LineStatus.DUPLICATE, ""
            state.m110 = (n, cs)
            state.crc = bool(crc_ok)
            state.resend_asked = False
            cmd = _strip_parens(line[q:star])
            m = _m110_number(cmd)
            state.last_n = n if m is None else m
            state.recent.clear()
            return LineStatus.COMMAND, cmd
        behind = state.last_n - n
        if behind == -1:
            state.last_n = n
            state.recent[n & 3] = cs
            state.m110 = None
            state.resend_asked = False
            # A numbered line always gets its ok, even with nothing in it.
            return LineStatus.COMMAND, _strip_parens(line[q:star])
        if 0 <= behind < 4 and state.recent.get(n & 3) == cs:
            return LineStatus.DUPLICATE, ""
        if state.resend_asked and behind < 0:
            return LineStatus.BEYOND_RESEND, ""
        return LineStatus.BAD_LINE_NUMBER, ""
    if too_long:
        return LineStatus.TOO_LONG, ""
    if star is not None:
        return LineStatus.NO_LINE_NUMBER, ""
    cmd = _strip_parens(line[p:])
    if not cmd:
        return LineStatus.EMPTY, ""
    if _is_m110(cmd):
        m = _m110_number(cmd)
        if m is not None:
            state.last_n = m
            state.recent.clear()
            state.m110 = None
    return LineStatus.COMMAND, cmd
