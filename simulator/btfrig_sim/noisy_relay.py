"""A corrupting man-in-the-middle between a host and a simulated rig, on real ptys.

`NoisyRelay` offers its own pty (`path`) to the host and forwards to the rig's pty
(the twin's or the simavr harness's). Bytes the host sends pass line by line: a whole
line is dropped with probability `drop_rate`, and each byte that is passed on has one
random bit flipped with probability `corrupt_rate` (the line end included, so a line
can run into the next). What the rig prints comes back unchanged. One seeded
`random.Random` draws every decision, so a seed replays the same damage.

Like a USB serial adapter, the relay opens the rig's port when the host opens its own
and closes it when the host closes, so the rig resets on each connect (DTR) and the
host sees the boot banner as it would on the board.

Run alone: `python -m btfrig_sim.noisy_relay RIG_PORT --corrupt 0.01 --drop 0.001
--seed 3` prints `serial: PATH` and relays until interrupted.
"""

from __future__ import annotations

import argparse
import errno
import os
import random
import select
import sys
import threading
import time
import tty
from dataclasses import dataclass, field

from btfrig_sim.ptywatch import OpenWatcher


@dataclass
class RelayStats:
    """What the relay did to the host's bytes."""

    lines: int = 0
    dropped_lines: int = 0
    bytes: int = 0
    flipped_bytes: int = 0
    opens: int = 0
    damaged: list[tuple[str, str]] = field(default_factory=list)  # (sent, delivered or "")
    # What the rig said about it (its lines pass unchanged): receive-ring overflows,
    # resend requests, and the last line it printed.
    overflows: int = 0
    resend_requests: int = 0
    rig_lines: int = 0
    last_rig_line: str = ""


class NoisyRelay:
    """Relays a host's pty to a rig's pty, damaging the host's lines at seeded rates."""

    def __init__(self, rig_port: str, *, corrupt_rate: float = 0.0, drop_rate: float = 0.0,
                 seed: int = 0, keep_damaged: int = 2000) -> None:
        for name, rate in (("corrupt_rate", corrupt_rate), ("drop_rate", drop_rate)):
            if not 0.0 <= rate <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {rate!r}")
        self.rig_port = rig_port
        self.corrupt_rate = corrupt_rate
        self.drop_rate = drop_rate
        self.stats = RelayStats()
        self._keep = keep_damaged
        self._rng = random.Random(seed)
        self._master, slave = os.openpty()
        tty.setraw(slave)  # raw before the host opens it: no echo, no line discipline
        self.path = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(self._master, False)
        self._opens = OpenWatcher(self.path)
        self._rig: int | None = None
        self._line = b""
        self._to_rig = b""
        self._to_host = b""
        self._rig_line = b""
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="noisy-relay", daemon=True)

    # ------------------------------------------------------------------ life cycle
    def start(self) -> "NoisyRelay":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5)
        self._close_rig()
        os.close(self._master)
        self._opens.close()

    def __enter__(self) -> "NoisyRelay":
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # ------------------------------------------------------------------ damage
    def _damage(self, line: bytes) -> bytes:
        """One host line (with its end) as the rig receives it."""
        self.stats.lines += 1
        if self.drop_rate and self._rng.random() < self.drop_rate:
            self.stats.dropped_lines += 1
            self._note(line, b"")
            return b""
        out = bytearray(line)
        if self.corrupt_rate:
            for i in range(len(out)):
                if self._rng.random() < self.corrupt_rate:
                    out[i] ^= 1 << self._rng.randrange(8)
                    self.stats.flipped_bytes += 1
        self.stats.bytes += len(out)
        if out != line:
            self._note(line, bytes(out))
        return bytes(out)

    def _note(self, sent: bytes, got: bytes) -> None:
        if len(self.stats.damaged) < self._keep:
            self.stats.damaged.append((sent.decode("latin-1"), got.decode("latin-1")))

    # ------------------------------------------------------------------ plumbing
    def _open_rig(self) -> None:
        self._close_rig()
        self._rig = os.open(self.rig_port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        tty.setraw(self._rig)
        self.stats.opens += 1

    def _close_rig(self) -> None:
        if self._rig is not None:
            os.close(self._rig)
            self._rig = None
        self._line = self._to_rig = self._to_host = b""

    def _run(self) -> None:
        host_open = False
        while not self._stop.is_set():
            if self._opens.opened():
                host_open = True
                self._open_rig()  # a fresh open resets the rig, as DTR does
            poller = select.poll()
            poller.register(self._master, select.POLLIN)
            if self._rig is not None:
                poller.register(self._rig, select.POLLIN)
            events = dict(poller.poll(5))
            if events.get(self._master, 0) & select.POLLHUP:
                if host_open:
                    host_open = False
                    self._close_rig()
                time.sleep(0.005)  # no host: the master reports HUP at once
                continue
            self._from_host()
            self._from_rig()
            self._flush()

    def _read(self, fd: int) -> bytes:
        try:
            return os.read(fd, 4096)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EIO):
                return b""
            raise

    def _from_host(self) -> None:
        data = self._read(self._master)
        if not data:
            return
        if self._rig is None:
            return  # nobody at the rig's end yet: a board without power hears nothing
        self._line += data
        while True:
            ends = [i for i in (self._line.find(b"\n"), self._line.find(b"\r")) if i >= 0]
            if not ends:
                break
            cut = min(ends) + 1
            line, self._line = self._line[:cut], self._line[cut:]
            self._to_rig += self._damage(line)

    def _from_rig(self) -> None:
        if self._rig is not None:
            data = self._read(self._rig)
            self._to_host += data
            self._count_rig_lines(data)

    def _count_rig_lines(self, data: bytes) -> None:
        *lines, self._rig_line = (self._rig_line + data).split(b"\n")
        for line in lines:
            if b"Serial receive overflow" in line:
                self.stats.overflows += 1
            elif line.startswith(b"Resend:"):
                self.stats.resend_requests += 1
            self.stats.rig_lines += 1
            if line.strip():
                self.stats.last_rig_line = line.strip().decode("latin-1")

    def _write(self, fd: int | None, data: bytes) -> bytes:
        if fd is None or not data:
            return data
        try:
            n = os.write(fd, data)
        except OSError as e:
            if e.errno in (errno.EAGAIN, errno.EIO):
                return data
            raise
        return data[n:]

    def _flush(self) -> None:
        self._to_rig = self._write(self._rig, self._to_rig)
        self._to_host = self._write(self._master, self._to_host)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m btfrig_sim.noisy_relay", description=__doc__.split("\n\n")[0])
    ap.add_argument("rig_port", help="the simulated rig's serial port (from `btfrig sim serve`)")
    ap.add_argument("--corrupt", type=float, default=0.0, help="probability that a byte gets one bit flipped")
    ap.add_argument("--drop", type=float, default=0.0, help="probability that a whole line is dropped")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    try:
        relay = NoisyRelay(args.rig_port, corrupt_rate=args.corrupt, drop_rate=args.drop, seed=args.seed)
    except (ValueError, OSError) as e:
        print(f"noisy_relay: {e}", file=sys.stderr)
        return 2
    with relay:
        print(f"serial: {relay.path}", flush=True)
        try:
            while True:
                time.sleep(1)
        except KeyboardInterrupt:
            pass
    return 0


if __name__ == "__main__":
    sys.exit(main())
