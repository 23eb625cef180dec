"""The host's serial link to the rig firmware, in Marlin's dialect.

`RigLink` opens the port (which resets a Mega), waits for `start`, numbers the line
counter with `M110`, and then sends one command at a time as `N<n> <command>*<xor>`,
collecting every line up to its `ok`. It answers `Resend:` requests, treats
`echo:busy:` as a keepalive, nudges a line whose end may have been lost, and gives up
with an error that names the command and its line number instead of waiting forever.

It runs unchanged against the real board, the firmware in simavr and the Python twin
(anything with pyserial's read/write/readline, see btfrig_sim.twin.transport.TwinPort).
"""

from __future__ import annotations

import time
from typing import Protocol

from btfrig.link.line_protocol import (BAUD, FirmwareError, LinkError, LinkTimeout, Reply, is_line_error, numbered,
                                       parse_counts, resend_request)


class SerialLike(Protocol):
    timeout: float | None

    def write(self, data: bytes) -> int | None: ...
    def readline(self) -> bytes: ...
    def close(self) -> None: ...


class RigLink:
    """One connection to the firmware. Use as a context manager or call close()."""

    def __init__(self, port: str | SerialLike, *, baud: int = BAUD, start_timeout_s: float = 10.0,
                 timeout_s: float = 15.0, nudge_s: float = 1.0, max_resends: int = 8,
                 resend_settle_s: float = 0.05, wait_for_start: bool = True,
                 hello_after_s: float = 3.0) -> None:
        self.timeout_s = timeout_s
        self.hello_after_s = hello_after_s
        self.nudge_s = nudge_s
        self.max_resends = max_resends
        self.resend_settle_s = resend_settle_s
        self.port_name = port if isinstance(port, str) else type(port).__name__
        if isinstance(port, str):
            import serial  # pyserial

            try:
                self._port: SerialLike = serial.Serial(port, baud, timeout=0.1)
            except serial.SerialException as e:
                raise LinkError(f"cannot open serial port {port}: {e}") from e
        else:
            self._port = port
            self._port.timeout = 0.1
        self.next_n = 0
        self._history: dict[int, str] = {}
        self.boot_lines: list[str] = []
        self.unsolicited: list[str] = []
        if wait_for_start:
            self._wait_start(start_timeout_s)
        # The boot banner's remaining lines arrive before M110's ok.
        self.boot_lines += self.send("M110 N0", number=0).lines

    # ------------------------------------------------------------------ reading
    def _readline(self) -> str | None:
        try:
            raw = self._port.readline()
        except OSError as e:
            raise LinkError(f"serial link {self.port_name} lost: {e}") from e
        except Exception as e:  # pyserial's SerialException is not an OSError
            if type(e).__name__ == "SerialException":
                raise LinkError(f"serial link {self.port_name} lost: {e}") from e
            raise
        if not raw:
            return None
        return raw.decode("latin-1").strip("\r\n")

    def _wait_start(self, timeout_s: float) -> None:
        """Waits for the boot banner. A board that did not reset on open (auto-reset
        disabled, a port reopened too fast) never prints it: after a few quiet seconds
        a bare newline and M110 (sent next) find out whether anyone is listening."""
        deadline = time.monotonic() + timeout_s
        quiet_since = time.monotonic()
        while time.monotonic() < deadline:
            line = self._readline()
            if line is None:
                if time.monotonic() - quiet_since > self.hello_after_s:
                    return
                continue
            quiet_since = time.monotonic()
            if line.startswith("start"):
                self.boot_lines = [line]
                return
        raise LinkTimeout(f"no 'start' from the firmware on {self.port_name} within {timeout_s:g} s "
                          "(is the board powered, the firmware flashed, the port right?)")

    # ------------------------------------------------------------------ sending
    def _write(self, text: str) -> None:
        try:
            self._port.write((text + "\n").encode("ascii"))
        except OSError as e:
            raise LinkError(f"serial link {self.port_name} lost while sending {text!r}: {e}") from e

    def send(self, command: str, *, number: int | None = None, check: bool = False,
             timeout_s: float | None = None) -> Reply:
        """Sends one command and returns its reply. With check=True an `Error:` line
        (other than a line error that a resend fixed) raises FirmwareError."""
        command = command.strip()
        if not command or "\n" in command or "*" in command:
            raise ValueError(f"not a single G-code command: {command!r}")
        n = self.next_n if number is None else number
        self.next_n = n + 1
        self._history[n] = numbered(n, command)
        self._history.pop(n - 64, None)
        reply = Reply(command, n)
        self._write(self._history[n])
        self._collect(reply, n, self.timeout_s if timeout_s is None else timeout_s)
        if check and reply.errors:
            raise FirmwareError(f"firmware error on line {n} ({command!r}): {reply.errors[0]}", reply)
        return reply

    def _collect(self, reply: Reply, n: int, timeout_s: float) -> None:
        last_heard = time.monotonic()
        last_nudge = last_heard
        resend_to: int | None = None
        while True:
            line = self._readline()
            now = time.monotonic()
            if line is None:
                if now - last_heard > timeout_s:
                    raise LinkTimeout(f"no reply to {reply.command!r} (line {n}) within {timeout_s:g} s"
                                      f" on {self.port_name}; last lines: {reply.lines[-3:]}")
                if now - last_nudge > self.nudge_s:
                    # If the line's end was lost on the wire, a bare newline completes it;
                    # the firmware ignores an empty line otherwise.
                    self._write("")
                    last_nudge = now
                continue
            last_heard = last_nudge = now
            if not line:
                continue
            if line.startswith("echo:busy:"):
                reply.busy += 1
                continue
            if line.startswith("start"):
                raise LinkError(f"the board reset while running {reply.command!r} (line {n})")
            r = resend_request(line)
            if r is not None:
                resend_to = r if resend_to is None else min(resend_to, r)
                continue
            if line.startswith("ok"):
                if resend_to is None:
                    reply.ok = line
                    return
                r, resend_to = self._settle_resends(resend_to)
                if r > n:
                    # The firmware already has this line: the request was for a copy.
                    reply.ok = line
                    return
                reply.resends += 1
                if reply.resends > self.max_resends:
                    raise LinkError(f"line {n} ({reply.command!r}) still garbled after {self.max_resends} resends"
                                    f" on {self.port_name}")
                if r not in self._history:
                    raise LinkError(f"firmware asked to resend line {r}, which was never sent "
                                    f"(sending line {n}, {reply.command!r})")
                for k in range(r, n + 1):
                    self._write(self._history[k])
                continue
            if is_line_error(line):
                continue  # answered by the Resend that follows
            reply.lines.append(line)

    def _settle_resends(self, first: int) -> tuple[int, None]:
        """Gathers any further Resend requests arriving right after the first (one garbled
        line can come out as two fragments), so the line is resent once, not twice."""
        r = first
        deadline = time.monotonic() + self.resend_settle_s
        while time.monotonic() < deadline:
            line = self._readline()
            if line is None:
                continue
            asked = resend_request(line)
            if asked is not None:
                r = min(r, asked)
            elif line.startswith("ok") or is_line_error(line):
                continue
            else:
                self.unsolicited.append(line)
        return r, None

    # ------------------------------------------------------------------ conveniences
    def counts(self) -> dict[str, int]:
        reply = self.send("M114", check=True)
        for ln in reply.lines:
            if "Count" in ln:
                return parse_counts(ln)
        raise LinkError(f"M114 (line {reply.line_number}) gave no position line: {reply.lines}")

    def close(self) -> None:
        try:
            self._port.close()
        except OSError:
            pass

    def __enter__(self) -> "RigLink":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
