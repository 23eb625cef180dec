"""Marlin's numbered line protocol, as plain functions on text: no port, no clock.

A host line is `N<n> <command>*<xor>`, where the checksum is the XOR of every byte before
the `*`. The firmware answers each line with zero or more lines and an `ok`; a line that
arrived garbled is answered with `Error:` naming the fault and `Resend: <n>`.
`btfrig.link.riglink.RigLink` drives a port with these pieces.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

from btfrig.errors import BtfrigError

BAUD = 115200
_RESEND = re.compile(r"^(?:resend|rs)[: ]\s*(\d+)", re.IGNORECASE)
# The firmware's line-error messages; each is followed by a Resend request.
LINE_ERRORS = ("Line Number is not Last Line Number+1", "checksum mismatch",
               "No Checksum with line number", "No Line Number with checksum")
_COUNT = re.compile(r"Count\s+(.*)$")


class LinkError(BtfrigError):
    """The link to the firmware failed (port lost, board reset, resends exhausted)."""


class LinkTimeout(LinkError):
    """The firmware said nothing for too long."""


class FirmwareError(BtfrigError):
    """The firmware answered a command with an `Error:` line."""

    def __init__(self, message: str, reply: "Reply") -> None:
        super().__init__(message)
        self.reply = reply


@dataclass
class Reply:
    """Everything the firmware printed for one command, up to and including its ok."""

    command: str
    line_number: int
    lines: list[str] = field(default_factory=list)  # without busy keepalives and the ok
    ok: str = "ok"
    busy: int = 0
    resends: int = 0

    @property
    def errors(self) -> list[str]:
        return [ln for ln in self.lines if ln.startswith("Error:")]

    def value(self, prefix: str) -> str | None:
        """The first reply line starting with prefix, minus the prefix."""
        for ln in self.lines:
            if ln.startswith(prefix):
                return ln[len(prefix):]
        return None


def checksum(text: str) -> int:
    cs = 0
    for b in text.encode("ascii"):
        cs ^= b
    return cs


def numbered(n: int, command: str) -> str:
    body = f"N{n} {command}"
    return f"{body}*{checksum(body)}"


def resend_request(line: str) -> int | None:
    """The line number a `Resend: n` (or `rs n`) line asks for, else None."""
    m = _RESEND.match(line)
    return int(m.group(1)) if m else None


def is_line_error(line: str) -> bool:
    """True for the `Error:` lines that report a garbled line (a Resend follows them)."""
    return line.startswith("Error:") and any(e in line for e in LINE_ERRORS)


def parse_counts(m114_line: str) -> dict[str, int]:
    """`X:.. Y:.. Count X:10 Y:-3 ...` -> {"X": 10, "Y": -3, ...}."""
    m = _COUNT.search(m114_line)
    if not m:
        raise LinkError(f"M114 reply has no Count part: {m114_line!r}")
    out = {}
    for word in m.group(1).split():
        axis, _, value = word.partition(":")
        out[axis] = int(value)
    return out
