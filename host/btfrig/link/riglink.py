"""The host's serial link to the rig firmware, in Marlin's dialect.

`RigLink(port)` does no I/O; `connect()` opens the port (which resets a Mega), waits
for `start`, numbers the line counter with `M110`, and starts a reader thread. Then
`send()` puts one numbered line in flight at a time, `N<n> <command>*<xor>`, and
collects the firmware's reply up to its `ok`. The design, and why it never runs a line
twice nor takes one line's `ok` for another's, is in docs/firmware-protocol.md
("The host's side of the link"). In short:

- Every `ok` closes one *segment* of reply lines, and the firmware answers each line it
  reads with exactly one segment. A segment holding a line error (`Error:checksum
  mismatch`, ...) and its `Resend: r` answers a damaged copy; one holding
  `echo:Unknown command: "<text>"` for text the host did not send answers a fragment
  of a damaged line. Neither is taken as the command's reply.
- After a line error the host waits for a short quiet spell, so that every fragment of
  the damaged copy has been answered, then looks at the *latest* `Resend: r`: r = n
  means line n was not taken (resend one copy), r = n + 1 means it was (wait for its
  reply), r < n is an answer to an older copy and changes nothing.
- After a silence (no byte at all for `resend_after_s`, longer than the firmware's busy
  keepalive interval, so the firmware is not working on the line) the host resends the
  last line: a line lost on the wire is then run once, and a line that was run already
  is refused by its number and answered as a duplicate.
- Refusals (`Error:` lines other than line errors, `echo:Unknown command`, and the
  recoverable `echo:` refusals) are collected in `Reply.refusals`; `check=True` turns
  them into `FirmwareError`.

Lines the firmware prints on its own (busy keepalives, an end-stop report, the boot
banner after a reset) are handed to listeners as they arrive. A reset or a lost port
makes the command in flight fail with `BoardReset` / `LinkError`; the link itself
reconnects (reopening the port, renumbering), so the caller decides what the reset
costs (a reset board has lost its position and homing).

It runs unchanged against the real board, the firmware in simavr and the Python twin
(anything with pyserial's write/readline, see btfrig_sim.twin.transport.TwinPort;
ports that are not thread-safe are read from the calling thread instead).
"""

from __future__ import annotations

import queue
import threading
import time
from typing import Protocol

from btfrig.link.line_protocol import (BAUD, CRC_CAPABILITY, JOINT_OF_AXIS, BoardReset, FirmwareError, LineNoise,
                                       LinkError, LinkTimeout, Listener, Reply, duplicate_of, is_line_error, line_kind, numbered, parse_counts,
                                       quotes_other_bytes, resend_request, unknown_command, asked_for)


GARBLED_SENDS = 4  # sends of a line the wire keeps garbling into other, refused text


def garbled_in_transit(reply: Reply) -> bool:
    """Every error of `reply` is a refusal that quotes other bytes than the line sent (an
    unknown command, a bad number or word the host did not write): the line arrived as
    other text, checksum intact, and nothing ran."""
    return bool(reply.errors) and all(quotes_other_bytes(e, reply.command) for e in reply.errors)


class SerialLike(Protocol):
    timeout: float | None

    def write(self, data: bytes) -> int | None: ...
    def readline(self) -> bytes: ...
    def close(self) -> None: ...


class _Lost:
    """Put on the reader's queue when the port fails."""

    def __init__(self, error: Exception) -> None:
        self.error = error


class RigLink:
    """One connection to the firmware. `connect()` (or `with`) before sending."""

    def __init__(self, port: str | SerialLike, *, baud: int = BAUD, start_timeout_s: float = 10.0,
                 timeout_s: float = 15.0, resend_after_s: float = 3.0, max_resends: int = 24,
                 resend_settle_s: float = 0.05, wait_for_start: bool = True,
                 hello_after_s: float = 3.0, reconnect_s: float = 10.0,
                 axis_joints: dict[str, str] | None = None, threaded: bool | None = None,
                 crc: bool = True) -> None:
        self.timeout_s = timeout_s
        self.start_timeout_s = start_timeout_s
        self.hello_after_s = hello_after_s
        self.resend_after_s = resend_after_s
        self.max_resends = max_resends
        self.resend_settle_s = resend_settle_s
        self.wait_for_start = wait_for_start
        self.reconnect_s = reconnect_s
        self.baud = baud
        # Ask for the CRC-32 check at connect when the firmware offers it (M115), and
        # whether the lines carry it now (a reset board is back on the XOR).
        self.ask_crc = crc
        self.crc = False
        self.axis_joints = dict(axis_joints or JOINT_OF_AXIS)
        self._path = port if isinstance(port, str) else None
        self.port_name = port if isinstance(port, str) else type(port).__name__
        self._given: SerialLike | None = None if isinstance(port, str) else port
        # A real serial port may be read on one thread and written on another; an
        # in-process port (the twin's TwinPort) runs the twin inside readline and is not.
        self._threaded = (self._path is not None) if threaded is None else threaded
        self._port: SerialLike | None = None
        self._lines: queue.Queue[str | _Lost] = queue.Queue()
        self._partial = b""
        self._reader: threading.Thread | None = None
        self._stop_reader = threading.Event()
        self._listeners: list[Listener] = []
        self.trace: list[str] | None = None  # set to a list to record the conversation ("> " sent, "< " read)
        self._in_flight = False
        self.next_n = 0
        self._history: dict[int, str] = {}
        self.boot_lines: list[str] = []
        self.unsolicited: list[str] = []
        self.resets = 0
        self._connected_once = False
        self.stats = {"sent": 0, "resends": 0, "silence_resends": 0, "duplicates": 0, "stale": 0, "garbled": 0}

    # ------------------------------------------------------------------ connecting
    @property
    def connected(self) -> bool:
        return self._port is not None

    def add_listener(self, fn: Listener) -> None:
        """fn(kind, line) is called for each busy keepalive, end-stop report, reset banner
        and line that arrives with no command in flight, as it arrives (on the reader
        thread for a real port)."""
        self._listeners.append(fn)

    def connect(self) -> "RigLink":
        """Opens the port, waits for the boot banner and numbers the lines from 0."""
        if self._port is None:
            self._open()
        if self.wait_for_start:
            self._wait_start(self.start_timeout_s)
        # The boot banner's remaining lines arrive before M110's ok.
        self.boot_lines += self._drain()
        self._connected_once = True
        self.crc = False
        self.boot_lines += self.send("M110 N0", number=0).lines
        self._negotiate_crc()
        return self

    def _negotiate_crc(self) -> None:
        """If the firmware offers `Cap:LINE_CRC32`, numbers the lines again with an M110
        that carries a CRC-32: from then on every line carries one (docs/firmware-protocol.md,
        "A stronger check"). A garble that still parses is then caught before it runs."""
        if not self.ask_crc:
            return
        if CRC_CAPABILITY not in self.send("M115").lines:
            return
        self.crc = True
        n = self.next_n
        self.send(f"M110 N{n}", number=n)

    def _open(self) -> None:
        if self._given is not None:
            self._port = self._given
            self._port.timeout = 0.1
        else:
            import serial  # pyserial

            try:
                self._port = serial.Serial(self._path, self.baud, timeout=0.1)
            except (serial.SerialException, OSError) as e:
                raise LinkError(f"cannot open serial port {self._path}: {e}") from e
        self._lines = queue.Queue()
        self._partial = b""
        if self._threaded:
            self._stop_reader = threading.Event()
            self._reader = threading.Thread(target=self._read_loop, args=(self._port, self._stop_reader),
                                            name=f"riglink-reader {self.port_name}", daemon=True)
            self._reader.start()

    def _close_port(self) -> None:
        self._stop_reader.set()
        port, self._port = self._port, None
        if self._reader is not None and self._reader is not threading.current_thread():
            self._reader.join(timeout=2)
        self._reader = None
        if port is not None:
            try:
                port.close()
            except Exception:  # a port that is already gone cannot be closed twice
                pass

    def reconnect(self) -> None:
        """Reopens the port (resetting a Mega) and renumbers; tries for `reconnect_s`
        (a USB port that was unplugged comes back under the same name)."""
        self._close_port()
        deadline = time.monotonic() + self.reconnect_s
        while True:
            try:
                self.boot_lines = []
                self._open()
                break
            except LinkError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.2)
        self.connect()
        self.resets += 1

    def _wait_start(self, timeout_s: float) -> None:
        """Waits for the boot banner. A board that did not reset on open (auto-reset
        disabled, a port reopened too fast) never prints it: after a few quiet seconds
        M110 (sent next) finds out whether anyone is listening."""
        deadline = time.monotonic() + timeout_s
        quiet_since = time.monotonic()
        while time.monotonic() < deadline:
            line = self._next_line(0.1)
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

    # ------------------------------------------------------------------ reading
    def _read_raw(self, port: SerialLike) -> str | None:
        try:
            raw = port.readline()
        except OSError as e:
            raise LinkError(f"serial link {self.port_name} lost: {e}") from e
        except Exception as e:  # pyserial's SerialException is not an OSError
            if type(e).__name__ in ("SerialException", "PortNotOpenError"):
                raise LinkError(f"serial link {self.port_name} lost: {e}") from e
            raise
        if not raw:
            return None
        if not raw.endswith(b"\n"):
            # pyserial's readline gives up at its timeout with half a line: keep it until
            # the rest arrives (a slow board, a loaded simulator), never judge half a line.
            self._partial += raw
            return None
        raw, self._partial = self._partial + raw, b""
        return raw.decode("latin-1").strip("\r\n")

    def _announce(self, line: str) -> None:
        kind = line_kind(line) or (None if self._in_flight else "unprompted")
        if kind is None:
            return
        for fn in list(self._listeners):
            fn(kind, line)

    def _read_loop(self, port: SerialLike, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                line = self._read_raw(port)
            except LinkError as e:
                if not stop.is_set():
                    self._lines.put(_Lost(e))
                return
            if line is None:
                continue
            self._announce(line)
            self._lines.put(line)

    def _next_line(self, wait_s: float) -> str | None:
        """The next line from the firmware, or None after wait_s of nothing."""
        if self._port is None:
            raise LinkError(f"serial link {self.port_name} is not connected (call connect() first)")
        if not self._threaded:
            line = self._read_raw(self._port)
            if line is not None:
                self._announce(line)
            return line
        try:
            item = self._lines.get(timeout=wait_s)
        except queue.Empty:
            return None
        if isinstance(item, _Lost):
            self._close_port()
            raise item.error
        if self.trace is not None:
            self.trace.append("< " + item)
        return item

    def poll(self) -> list[str]:
        """Lines that arrived with no command in flight (listeners have seen them)."""
        out = self._drain()
        self.unsolicited += out
        return out

    def _drain(self) -> list[str]:
        out: list[str] = []
        if self._threaded and self._port is not None:
            while True:
                try:
                    item = self._lines.get_nowait()
                except queue.Empty:
                    break
                if isinstance(item, _Lost):
                    self._close_port()
                    raise item.error
                out.append(item)
        return out

    # ------------------------------------------------------------------ sending
    def _write(self, text: str) -> None:
        if self._port is None:
            raise LinkError(f"serial link {self.port_name} is not connected (call connect() first)")
        if self.trace is not None:
            self.trace.append("> " + text)
        try:
            # Two line ends: should a damaged byte hide one, the other still ends the
            # line, so the firmware answers at once instead of waiting for a silence.
            # The empty line between them is ignored (no reply), as in Marlin.
            self._port.write((text + "\r\n").encode("ascii"))
        except Exception as e:  # OSError, or pyserial's SerialException
            if isinstance(e, OSError) or type(e).__name__ in ("SerialException", "PortNotOpenError"):
                self._close_port()
                raise LinkError(f"serial link {self.port_name} lost while sending {text!r}: {e}") from e
            raise

    def send(self, command: str, *, number: int | None = None, check: bool = False,
             timeout_s: float | None = None) -> Reply:
        """Sends one command and returns its reply. With check=True a refusal (an
        `Error:` line other than a line error a resend fixed, an unknown command, an
        `echo:` refusal) raises FirmwareError."""
        command = command.strip()
        if not command or "\n" in command or "\r" in command or "*" in command or ";" in command:
            raise ValueError(f"not a single G-code command: {command!r}")
        if self._port is None:
            if not self._connected_once or self._path is None:
                raise LinkError(f"serial link {self.port_name} is not connected (call connect() first)")
            self.reconnect()  # the port was lost on an earlier command: open it again
        for _ in range(GARBLED_SENDS):
            reply = self._send_line(command, number, timeout_s)
            if number is not None or not garbled_in_transit(reply):
                break
            # The line was damaged on the wire into text the host did not send, in a way
            # the 8-bit checksum cannot see (two flips of one bit), and refused: nothing
            # ran, so it goes again as a new line.
            self.stats["garbled"] += 1
        if check and reply.refusals:
            raise FirmwareError(f"firmware refused line {reply.line_number} ({command!r}): {reply.refusals[0]}", reply)
        return reply

    def _send_line(self, command: str, number: int | None, timeout_s: float | None) -> Reply:
        stale = self.poll()  # answers to older copies, and unprompted lines
        if any(line.startswith("start") for line in stale):
            self._resync_after_reset(stale)
        n = self.next_n if number is None else number
        self.next_n = n + 1
        self._history[n] = numbered(n, command, crc=self.crc)
        self._history.pop(n - 64, None)
        reply = Reply(command, n)
        self._in_flight = True
        try:
            self._write(self._history[n])
            self.stats["sent"] += 1
            self._collect(reply, n, self.timeout_s if timeout_s is None else timeout_s)
        finally:
            self._in_flight = False
        return reply

    def _resync_after_reset(self, lines: list[str]) -> None:
        self.boot_lines = lines[[ln.startswith("start") for ln in lines].index(True):]
        self.resets += 1
        self.crc = False  # the reset board checks the XOR again
        self.boot_lines += self.send("M110 N0", number=0).lines
        self._negotiate_crc()

    def _collect(self, reply: Reply, n: int, timeout_s: float) -> None:
        """Reads segments (the lines up to each ok) until one answers line n."""
        last_heard = last_sent = time.monotonic()
        segment: list[str] = []
        taken = False  # the firmware said it has line n (Resend: n+1)
        heard_busy = False
        pending_r: int | None = None  # the latest Resend of line-error answers not yet acted on
        decide_at: float | None = None  # when the firmware has been quiet long enough to act
        # M110 renumbers whatever the firmware's counter says, so it is always safe to repeat.
        renumbers = reply.command.startswith("M110")
        foreign: list[str] | None = None  # the last unknown-command answer for other text
        probing = False
        while True:
            now = time.monotonic()
            wait = 0.05 if decide_at is None else min(0.05, max(0.001, decide_at - now))
            line = self._next_line(wait)
            now = time.monotonic()
            if line is None:
                if decide_at is not None:
                    if now < decide_at:
                        continue
                    r, pending_r, decide_at = pending_r, None, None
                    last_sent = now
                    if r is None and foreign is not None and not taken:
                        # Only an unknown command came back: was it line n, garbled
                        # into another command, or a fragment? A copy finds out.
                        probing = True
                        self._resend(reply, n)
                        continue
                    if r is not None and r > n and probing and foreign is not None:
                        # Line n was taken, and what ran was the garbled text: a refusal.
                        reply.lines += foreign
                        return
                    if renumbers or (r == n and not taken):
                        self._resend(reply, n)
                    elif r is not None and r > n:
                        taken = True  # n was taken: its own reply is still to come
                    elif r is not None and not taken:
                        # The firmware's last line is r - 1 < n - 1: it is behind (a reply
                        # was taken for a line it never took; every answer after line
                        # n - 1's ok is to a line read after it, so none is older). It
                        # drops lines numbered past r while it waits for r: renumber it,
                        # then resend.
                        self.stats["stale"] += 1
                        self._renumber(n - 1)
                        self._resend(reply, n)
                    continue
                quiet = now - last_heard
                if quiet > timeout_s:
                    raise LinkTimeout(f"no reply to {reply.command!r} (line {n}) within {timeout_s:g} s"
                                      f" on {self.port_name}; last lines: {(reply.lines + segment)[-3:]}")
                if min(quiet, now - last_sent) > self.resend_after_s and not heard_busy:
                    if taken:
                        # The firmware has the line but its reply never came: lost on
                        # the way back. Answered as a duplicate; the caller asks again.
                        reply.duplicate = True
                        self.stats["duplicates"] += 1
                        return
                    # Silence: the line was lost on the wire (or its end was). Resend
                    # it whole; if the firmware has it, its number makes it a duplicate.
                    self._resend(reply, n, silence=True)
                    last_sent = now
                continue
            last_heard = now
            if decide_at is not None:
                decide_at = now + self.resend_settle_s  # not quiet yet
            if not line:
                continue
            kind = line_kind(line)
            if kind == "busy":
                reply.busy += 1
                heard_busy = True
                continue
            if kind == "reset":
                self._resync_after_reset([line] + self._drain_quiet())
                raise BoardReset(f"the board reset while running {reply.command!r} (line {n}) on {self.port_name}")
            if not line.startswith("ok"):
                segment.append(line)
                continue
            # An ok closes a segment: whose answer is it?
            dup = duplicate_of(line)
            if dup is not None:
                segment = []
                if dup == n:
                    # A copy of line n, which ran before: its own reply went before
                    # this (the firmware answers in order) or was lost on the way back.
                    # After a probe, what ran as line n was the garbled text: the
                    # unknown command is its reply.
                    if probing and foreign is not None:
                        reply.lines += foreign
                    reply.duplicate = True
                    self.stats["duplicates"] += 1
                    return
                self.stats["stale"] += 1  # a copy of an older line
                continue
            if any(is_line_error(s) for s in segment):
                # A line error behind a pending Resend names no Resend of its own: its
                # Last Line says the same. A line too long asks for nothing: the copy
                # in it was not taken.
                asked = [r for r in map(resend_request, segment) if r is not None] or \
                        [r for r in map(asked_for, segment) if r is not None]
                pending_r = asked[-1] if asked else (n if pending_r is None else pending_r)
                decide_at = now + self.resend_settle_s
                segment = []
                continue
            if self._foreign(segment, reply.command):
                # An unknown command the host did not send: a fragment of a damaged
                # line, or line n garbled into another; decided once all is quiet.
                foreign = segment
                decide_at = now + self.resend_settle_s
                segment = []
                continue
            reply.lines += [s for s in segment if resend_request(s) is None]
            reply.ok = line
            return

    @staticmethod
    def _foreign(segment: list[str], command: str) -> bool:
        """An unknown-command answer for text the host did not send: a fragment of a line
        split by a damaged byte, or a line garbled into another; either way not line n's."""
        return any((text := unknown_command(s)) is not None and text != command for s in segment)

    def _renumber(self, last: int) -> None:
        """`N<last> M110 N<last>`: the firmware's last line becomes `last` whatever it was
        (M110 is taken at any number and runs nothing)."""
        self.stats["renumbers"] = self.stats.get("renumbers", 0) + 1
        command = f"M110 N{last}"
        self._history[last] = numbered(last, command, crc=self.crc)
        self._write(self._history[last])
        self._collect(Reply(command, last), last, self.timeout_s)

    def _resend(self, reply: Reply, n: int, *, silence: bool = False) -> None:
        reply.resends += 1
        # Silences are bounded by timeout_s (a slow board may be quiet a while); answers
        # that keep saying "garbled" by max_resends.
        if not silence and reply.resends - reply.silence_resends > self.max_resends:
            raise LineNoise(f"line {n} ({reply.command!r}) still garbled after {self.max_resends} resends"
                            f" on {self.port_name}")
        self.stats["resends"] += 1
        if silence:
            self.stats["silence_resends"] += 1
            reply.silence_resends += 1
        self._write(self._history[n])

    def _drain_quiet(self) -> list[str]:
        out = []
        while (line := self._next_line(0.3)) is not None:
            out.append(line)
            if line.startswith("echo:btfrig firmware"):
                break
        return out

    # ------------------------------------------------------------------ conveniences
    def counts(self) -> dict[str, int]:
        """The firmware's live step counts (M114), keyed by joint id (S1..S4)."""
        reply = self.send("M114", check=True)
        for ln in reply.lines:
            if "Count" in ln:
                by_axis = parse_counts(ln)
                return {self.axis_joints.get(a, a): v for a, v in by_axis.items()}
        raise LinkError(f"M114 (line {reply.line_number}) gave no position line: {reply.lines}")

    def close(self) -> None:
        self._close_port()

    def __enter__(self) -> "RigLink":
        if self._port is None:
            self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
