"""How hosts reach the twin: a real pseudo-terminal, or an in-process port.

`TwinPty` gives the twin a /dev/pts path that pyserial, printcore or `screen` open like
the Mega's USB port. Like the Mega (DTR wired to RESET), opening the port resets the
board, so a host sees `start` every time it connects. Between commands the twin's clock
follows the wall clock (times `speed`), so a move started by G1 is really under way when
the next command arrives.

`TwinPort` is the in-process equivalent with pyserial's read/write/readline surface, for
tests that want no threads: time passes only while the twin waits for something.
"""

from __future__ import annotations

import errno
import os
import select
import threading
import time
import tty
from typing import Callable

from btfrig_sim.ptywatch import OpenWatcher

from .machine import FirmwareTwin

BOOT_DELAY_S = 0.1
# How far a waiting command may run the twin's clock ahead of the wall clock (times
# speed): short waits still take no wall time, long ones follow the wall clock.
LEAD_S = 60.0


class TwinPty:
    """Serves a FirmwareTwin on a pty from a background thread."""

    def __init__(self, twin: FirmwareTwin, *, speed: float = 1.0, reset_on_open: bool = True,
                 idle_clock: bool = True) -> None:
        self.twin = twin
        self.speed = speed
        self.reset_on_open = reset_on_open
        self.idle_clock = idle_clock
        self.lock = threading.Lock()
        self._master, slave = os.openpty()
        # Raw before any host opens it: nothing the twin prints may be echoed back.
        tty.setraw(slave)
        self.path = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(self._master, False)
        try:
            self._opens: OpenWatcher | None = OpenWatcher(self.path)
        except OSError:
            self._opens = None  # no inotify here: opens are seen by POLLHUP only
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._pending = b""
        self._hold_until = 0.0
        self.host_open = False
        self._anchor = (time.monotonic(), twin.time)
        self._holds = 0
        self._holds_lock = threading.Lock()
        twin.wait_hook = self._during_wait

    def start(self) -> "TwinPty":
        self._thread = threading.Thread(target=self._run, name="twin-pty", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread:
            self._thread.join(timeout=5)
        os.close(self._master)
        if self._opens:
            self._opens.close()

    def __enter__(self) -> "TwinPty":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def control(self, fn: Callable[[FirmwareTwin], object]) -> object:
        """Runs fn(twin) under the lock (faults, resets) and returns its result."""
        with self.lock:
            return fn(self.twin)

    def hold_clock(self) -> None:
        """The simulator is busy with work of its own that the rig would not wait for (the
        camera still rendering a frame its card already holds): the idle clock stops until
        `release_clock`. Any thread may call it; holds nest."""
        with self._holds_lock:
            self._holds += 1

    def release_clock(self) -> None:
        with self._holds_lock:
            self._holds = max(0, self._holds - 1)

    def _run(self) -> None:
        poller = select.poll()
        poller.register(self._master, select.POLLIN)
        last = time.monotonic()
        while not self._stop.is_set():
            events = poller.poll(5)
            hup = any(ev & select.POLLHUP for _, ev in events)
            # Only the time spent waiting here for the host runs the idle clock: the host's
            # latency is the rig's, but this thread's own work under the lock (commands,
            # events, output), a control call holding the lock, and a held clock are the
            # simulator's, and a real board would not have spent them (docs/simulator.md).
            waited = time.monotonic() - last
            opened = self._opens.opened() if self._opens else (not hup and not self.host_open)
            with self.lock:
                if opened:
                    self._host_changed(True)
                elif hup and self.host_open:
                    self._host_changed(False)
                if self.host_open:
                    self._pump()
                if self.idle_clock and not self._holds:
                    self.twin.idle_until(self.twin.time + waited * self.speed)
                if self.host_open and time.monotonic() >= self._hold_until:
                    self._flush()
                last = time.monotonic()
                self._anchor = (last, self.twin.time)
            if hup:
                time.sleep(0.005)  # no host: poll() reports HUP at once, do not spin

    def _during_wait(self, target: float) -> float:
        """The twin's wait_hook (lock held, a command waiting): the host's bytes go to the
        receive interrupt, the output leaves, and the clock keeps within LEAD_S."""
        self._pump()  # while a command runs, feed() only puts the bytes on the wire
        if time.monotonic() >= self._hold_until:
            self._flush()
        if self.speed <= 0:
            return target  # no idle clock (speed 0): waits run in closed form, as before
        wall0, sim0 = self._anchor
        allowed = sim0 + (time.monotonic() - wall0 + LEAD_S) * self.speed
        if target <= allowed:
            return target
        time.sleep(min(0.005, (target - allowed) / self.speed))
        allowed = sim0 + (time.monotonic() - wall0 + LEAD_S) * self.speed
        return max(self.twin.time, min(target, allowed))

    def _host_changed(self, is_open: bool) -> None:
        self.host_open = is_open
        self._pending = b""
        if is_open and self.reset_on_open:
            self.twin.reset("dtr")
            # The bootloader's pause: the host configures the port and flushes its
            # input before the banner arrives.
            self._hold_until = time.monotonic() + BOOT_DELAY_S
        else:
            self.twin.read()  # nobody was listening
        self.twin.emit("host", open=is_open)

    def _pump(self) -> None:
        while True:
            try:
                data = os.read(self._master, 4096)
            except OSError as e:
                if e.errno in (errno.EAGAIN, errno.EIO):
                    return
                raise
            if not data:
                return
            self.twin.feed(data)

    def _flush(self) -> None:
        self._pending += self.twin.read()
        while self._pending:
            try:
                n = os.write(self._master, self._pending)
            except OSError as e:
                if e.errno in (errno.EAGAIN, errno.EIO):
                    return
                raise
            self._pending = self._pending[n:]


class TwinPort:
    """A pyserial-like port wired straight into a FirmwareTwin (no pty, no thread).

    Opening it resets the twin, as opening the Mega's port does. A read that finds
    nothing lets `idle_s` of simulated time pass (so pending motion can finish)."""

    def __init__(self, twin: FirmwareTwin, *, timeout: float = 1.0, idle_s: float = 0.5,
                 reset_on_open: bool = True) -> None:
        self.twin = twin
        self.timeout = timeout
        self.idle_s = idle_s
        self._buf = b""
        self.is_open = True
        if reset_on_open:
            twin.reset("dtr")

    def write(self, data: bytes) -> int:
        self.twin.feed(bytes(data))
        return len(data)

    def flush(self) -> None:
        return None

    def _fill(self) -> None:
        self._buf += self.twin.read()
        if not self._buf:
            self.twin.idle_until(self.twin.time + self.idle_s)
            self._buf += self.twin.read()

    def read(self, size: int = 1) -> bytes:
        if not self._buf:
            self._fill()
        out, self._buf = self._buf[:size], self._buf[size:]
        return out

    def readline(self) -> bytes:
        while b"\n" not in self._buf:
            before = len(self._buf)
            self._fill()
            if len(self._buf) == before:
                break
        i = self._buf.find(b"\n")
        if i < 0:
            out, self._buf = self._buf, b""
        else:
            out, self._buf = self._buf[: i + 1], self._buf[i + 1 :]
        return out

    @property
    def in_waiting(self) -> int:
        self._buf += self.twin.read()
        return len(self._buf)

    def reset_input_buffer(self) -> None:
        self._buf = b""
        self.twin.read()

    def close(self) -> None:
        self.is_open = False
