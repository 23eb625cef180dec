"""The receive interrupt's emergency parser: M112, M410 and M108 are spotted as their bytes arrive.

A line that starts (after an optional N<number>) with M112 or M410 is recognised at the
first character after the code, before the line is complete, checked or queued, just as
the firmware's RX interrupt does it (docs/firmware-protocol.md); so M112 halts even when
its line later fails its checksum.
"""

from __future__ import annotations

NONE, KILL, QUICK_STOP = 0, 1, 2

_LINE_START, _LINE_NUMBER, _LETTER_M, _DIGITS, _SKIP = range(5)


class EmergencyParser:
    def __init__(self) -> None:
        self.state = _LINE_START
        self.value = 0

    def _finish(self) -> int:
        return KILL if self.value == 112 else QUICK_STOP if self.value in (410, 108) else NONE  # both verified

    def feed(self, c: str) -> int:
        digit = "0" <= c <= "9"
        if c in "\n\r":
            result = self._finish() if self.state == _DIGITS else NONE
            self.state = _LINE_START
            return result
        if self.state == _LINE_START:
            self.state = _LINE_NUMBER if c == "N" else _LETTER_M if c == "M" else \
                _LINE_START if c in " \t" else _SKIP
        elif self.state == _LINE_NUMBER:
            if c in " \t":
                self.state = _LINE_START
            elif c == "M":
                self.state = _LETTER_M
            elif not digit and c != "-":
                self.state = _SKIP
        elif self.state == _LETTER_M:
            if digit:
                self.value = int(c)
                self.state = _DIGITS
            else:
                self.state = _SKIP
        elif self.state == _DIGITS:
            if digit:
                self.value = 10000 if self.value >= 1000 else self.value * 10 + int(c)
            else:
                self.state = _SKIP
                return self._finish()
        return NONE


def caught_on_arrival(line: str) -> int:
    """What the parser made of a whole line (as the main loop re-checks it)."""
    p = EmergencyParser()
    result = NONE
    for c in line:
        result |= p.feed(c)
    return result | p.feed("\n")
