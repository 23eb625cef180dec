"""Marlin's serial line protocol as the firmware frames it: lines, comments, N and *.

Mirrors firmware/src/core/line_protocol.cpp: a line ends at '\\n' or '\\r', ';' starts a
comment, at most 96 characters are kept, and "N<n> ... *<cs>" is checked against the last
line number (M110 sets it).
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

MAX_LINE = 96


class LineStatus(enum.Enum):
    EMPTY = "empty"
    COMMAND = "command"
    TOO_LONG = "Line too long"
    BAD_LINE_NUMBER = "Line Number is not Last Line Number+1"
    BAD_CHECKSUM = "checksum mismatch"
    NO_CHECKSUM = "No Checksum with line number"
    NO_LINE_NUMBER = "No Line Number with checksum"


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


def checksum(text: str) -> int:
    cs = 0
    for b in text.encode("latin-1"):
        cs ^= b
    return cs


_INT = re.compile(r"-?[0-9]+")


def _read_int(s: str, pos: int) -> tuple[int, int] | None:
    m = _INT.match(s, pos)
    if not m:
        return None
    digits = m.group().lstrip("-")
    v = 0
    for ch in digits:
        if v < 10_000_000_000:
            v = v * 10 + int(ch)
    v = min(v, 2**31 - 1)
    return (-v if m.group().startswith("-") else v), m.end()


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


def frame_line(line: str, too_long: bool, state: LineState) -> tuple[LineStatus, str]:
    """Checks one line's envelope; returns the status and the bare command."""
    if too_long:
        return LineStatus.TOO_LONG, ""
    p = len(line) - len(line.lstrip(" \t"))
    star = line.rfind("*")
    star = None if star < 0 else star
    if line[p : p + 1] == "N" and (
        _is_digit(line[p + 1 : p + 2]) or (line[p + 1 : p + 2] == "-" and _is_digit(line[p + 2 : p + 3]))
    ):
        n, q = _read_int(line, p + 1)  # type: ignore[misc]
        # M110 is recognised by the first word after the number, comments and all.
        m110 = _is_m110(line[q:].lstrip(" \t"))
        if not m110 and n != state.last_n + 1:
            return LineStatus.BAD_LINE_NUMBER, ""
        if star is None:
            return LineStatus.NO_CHECKSUM, ""
        cs_text = line[star + 1 :].lstrip(" \t")
        got = _read_int(cs_text, 0)
        if not got:
            return LineStatus.BAD_CHECKSUM, ""
        cs, after = got
        if cs_text[after:].strip(" \t") or cs != checksum(line[:star]):
            return LineStatus.BAD_CHECKSUM, ""
        cmd = _strip_parens(line[q:star])
        new_n = n
        if m110:
            m = _m110_number(cmd)
            if m is not None:
                new_n = m
        state.last_n = new_n
        # A numbered line always gets its ok, even with nothing in it.
        return LineStatus.COMMAND, cmd
    if star is not None:
        return LineStatus.NO_LINE_NUMBER, ""
    cmd = _strip_parens(line[p:])
    if not cmd:
        return LineStatus.EMPTY, ""
    if _is_m110(cmd):
        m = _m110_number(cmd)
        if m is not None:
            state.last_n = m
    return LineStatus.COMMAND, cmd
