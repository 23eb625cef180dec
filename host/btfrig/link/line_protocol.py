"""Marlin's numbered line protocol, as plain functions on text: no port, no clock.

A host line is `N<n> <command>*<xor>`, where the checksum is the XOR of every byte before
the `*` (or, once the link has asked for it, their CRC-32: `Cap:LINE_CRC32`). The firmware answers each line it reads with zero or more lines and one `ok`;
a line that arrived garbled is answered with `Error:` naming the fault and
`Resend: <n>`; a refusal is an `Error:` line or an `echo:` refusal (Marlin's convention
for errors a host may recover from). `btfrig.link.riglink.RigLink` drives a port with
these pieces; docs/firmware-protocol.md ("The host's side of the link") says how.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import dataclass, field
from typing import Callable

from btfrig.errors import BtfrigError

BAUD = 115200
# The firmware's joint order on the G-code letters (docs/firmware-protocol.md, "Units").
JOINT_OF_AXIS = {"X": "S1", "Y": "S2", "Z": "S3", "A": "S4"}

RESEND = re.compile(r"^(?:resend|rs)[: ]\s*(\d+)", re.IGNORECASE)
LINE_ERRORS = ("Line Number is not Last Line Number+1", "checksum mismatch",
                "No Checksum with line number", "No Line Number with checksum")
UNKNOWN = re.compile(r'^echo:Unknown command:\s*"(.*)"\s*$')
# Refusals (the command did not run, the rig is not stopped) come on `echo:` lines, as
# Marlin reports them, so OctoPrint stays connected; `Error:` is kept for halts. To the
# host both mean "not done" (docs/firmware-protocol.md, "Refusals and halts").
REFUSAL_PREFIXES = ("Error:", "echo:Refused: ", "echo:Unknown command: ")
DUPLICATE = re.compile(r"^ok duplicate N(\d+)")
# A checksum-valid numbered line that did not parse: the firmware asks for it again
# (with `Resend:`), since it was most likely garbled in transit. A line error to the host.
ASKED_AGAIN = "echo:Not understood, asking again: "
# The capability the firmware offers in M115 for the CRC-32 check of numbered lines.
CRC_CAPABILITY = "Cap:LINE_CRC32:1"
# Refusals that quote the bytes they refused: the unknown command, the malformed value
# (after its letter), the stray word.
_QUOTING = re.compile(r'^echo:(?:Unknown command: |Refused: Bad number for ([A-Z]): |Refused: Bad word: )"(.*)"\s*$')


def is_line_error(line: str) -> bool:
    """A framing error: the line was not taken (no line number consumed, nothing run).
    `Line too long` counts: the host's lines are short, so one that arrives too long is
    two copies run together by a damaged line end."""
    if line.startswith(ASKED_AGAIN):
        return True
    return line.startswith("Error:") and (any(e in line for e in LINE_ERRORS) or "Line too long" in line)


def is_refusal(line: str) -> bool:
    """Whether a reply line says the firmware did not do what it was asked: a refusal
    (`echo:Refused: ...`, `echo:Unknown command: ...`) or a halt (`Error:` other than a
    line error)."""
    return line.startswith(REFUSAL_PREFIXES) and not is_line_error(line)


def quotes_other_bytes(refusal: str, command: str) -> bool:
    """Whether a refusal quotes bytes the host did not send (`echo:Refused: Bad number for
    A: "44.)97!88"` for `G1 A44.997188`): the line was damaged in transit, checksum and
    all, and nothing ran."""
    m = _QUOTING.match(refusal)
    if not m:
        return False
    letter, text = m.groups()
    if letter is None and refusal.startswith("echo:Unknown command: "):
        return text.strip() != command
    return (letter or "") + text not in command


def duplicate_of(ok_line: str) -> int | None:
    """The line number of an `ok duplicate N<n>` (a copy of a line already run), else None."""
    m = DUPLICATE.match(ok_line)
    return int(m.group(1)) if m else None


class LinkError(BtfrigError):
    """The link to the firmware failed (port lost, resends exhausted, out of step)."""


class LinkTimeout(LinkError):
    """The firmware said nothing for too long."""


class LineNoise(LinkError):
    """One line came back damaged so many times in a row that the serial line itself is
    the fault (a long or unshielded cable, a hub, motor wires beside it), not the line."""


class BoardReset(LinkError):
    """The board reset (its banner arrived) while a command was in flight. The link has
    renumbered itself; the board has lost its position, homing and unsaved settings."""


class FirmwareError(BtfrigError):
    """The firmware refused a command (an `Error:` line or an `echo:` refusal)."""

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
    silence_resends: int = 0  # of which sent after a silence
    # The firmware had already taken this line (a copy sent after a silence): its reply
    # was lost on the way back, so `lines` is empty and the caller must ask again.
    duplicate: bool = False

    @property
    def errors(self) -> list[str]:
        """Halts (`Error:`) and refusals (`echo:Refused: `, `echo:Unknown command: `): the
        firmware reports a refused command on an echo: line, as Marlin does, so that
        OctoPrint stays connected (docs/firmware-protocol.md)."""
        return [ln for ln in self.lines if ln.startswith(REFUSAL_PREFIXES)]

    @property
    def refusals(self) -> list[str]:
        """The same, minus line errors (a resend answered those)."""
        return [ln for ln in self.lines if is_refusal(ln)]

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


def crc32(text: str) -> int:
    """The CRC-32 (IEEE 802.3, zlib's) the firmware checks once a numbered M110 carried it."""
    return zlib.crc32(text.encode("ascii"))


def numbered(n: int, command: str, *, crc: bool = False) -> str:
    """`N<n> <command>*<check>`: the XOR, or the CRC-32 when `crc`."""
    body = f"N{n} {command}"
    return f"{body}*{crc32(body) if crc else checksum(body)}"


_COUNT = re.compile(r"Count\s+(.*)$")


def parse_counts(m114_line: str) -> dict[str, int]:
    """`X:.. Y:.. Count X:10 Y:-3 ...` -> {"X": 10, "Y": -3, ...} (G-code letters)."""
    m = _COUNT.search(m114_line)
    if not m:
        raise LinkError(f"M114 reply has no Count part: {m114_line!r}")
    out = {}
    for word in m.group(1).split():
        axis, _, value = word.partition(":")
        try:
            out[axis] = int(value)
        except ValueError:
            raise LinkError(f"M114 reply has a bad count {word!r}: {m114_line!r}") from None
    return out


def joint_counts(m114_line: str, letters: dict[str, str]) -> dict[str, int]:
    """The step counts of `letters` (joint id -> G-code letter) from an M114 reply;
    a LinkError names the axis a damaged or foreign line lacks."""
    by_letter = parse_counts(m114_line)
    missing = [f"{letter} ({jid})" for jid, letter in letters.items() if letter not in by_letter]
    if missing:
        raise LinkError(f"M114 reply lacks the count of {', '.join(missing)}: {m114_line!r}")
    return {jid: by_letter[letter] for jid, letter in letters.items()}


Listener = Callable[[str, str], None]  # (kind, line): "busy", "endstop", "reset", "unprompted"


def line_kind(line: str) -> str | None:
    """What an unprompted line announces, or None for ordinary reply lines."""
    if line.startswith("echo:busy"):
        return "busy"
    if line.startswith("start"):
        return "reset"
    if "Endstop hit" in line:
        return "endstop"
    return None


_LAST_LINE = re.compile(r"^Error:.*, Last Line: (-?\d+)")


def asked_for(line: str) -> int | None:
    """The line a line error stands for: its `Resend: n`, or, for a line-number error
    answered without one (a Resend is already pending), its `Last Line` + 1."""
    r = resend_request(line)
    if r is not None:
        return r
    m = _LAST_LINE.match(line)
    return int(m.group(1)) + 1 if m else None


def resend_request(line: str) -> int | None:
    """The line number a `Resend: n` (or `rs n`) line asks for, else None."""
    m = RESEND.match(line)
    return int(m.group(1)) if m else None


def unknown_command(line: str) -> str | None:
    """The text of an `echo:Unknown command: "<text>"` answer, else None."""
    m = UNKNOWN.match(line)
    return m.group(1).strip() if m else None
