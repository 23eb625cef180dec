"""Driving `btfrig calibrate KIND --device sim` at a real terminal (a pty), as a technician
would: read the prompt, "place" the target by typing the simulator's scene command,
then press Enter."""

from __future__ import annotations

import os
import pty
import re
import subprocess
import sys
import threading
import time
from pathlib import Path

ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")


class CalibrateAtTerminal:
    def __init__(self, kind: str, out: Path, *extra: str) -> None:
        master, slave = pty.openpty()
        self.master = master
        # The prompts and progress go to the terminal (stdin and stderr); the result (--json) to a pipe.
        self.proc = subprocess.Popen([sys.executable, "-m", "btfrig.cli", "calibrate", kind, "--device", "sim",
                                      "--out", str(out), "--json", *extra],
                                     stdin=slave, stderr=slave, stdout=subprocess.PIPE, text=True,
                                     env={**os.environ, "COLUMNS": "200"}, start_new_session=True)
        os.close(slave)
        self._text = ""
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        self._seen = 0  # where the next wait starts looking

    def _read(self) -> None:
        while True:
            try:
                chunk = os.read(self.master, 4096)
            except OSError:
                return
            if not chunk:
                return
            with self._lock:
                self._text += ANSI.sub("", chunk.decode(errors="replace").replace("\r", ""))

    @property
    def text(self) -> str:
        with self._lock:
            return self._text

    def wait_for(self, pattern: str, timeout_s: float = 240.0) -> re.Match:
        deadline = time.monotonic() + timeout_s
        rx = re.compile(pattern)
        while time.monotonic() < deadline:
            m = rx.search(self.text, self._seen)
            if m:
                self._seen = m.end()
                return m
            if self.proc.poll() is not None:
                time.sleep(0.3)  # the last output may still be on its way
                m = rx.search(self.text, self._seen)
                if m:
                    self._seen = m.end()
                    return m
                raise AssertionError(f"exited ({self.proc.returncode}) before {pattern!r}:\n{self.text[-3000:]}")
            time.sleep(0.05)
        raise AssertionError(f"no {pattern!r} within {timeout_s} s:\n{self.text[-3000:]}")

    def type(self, line: str) -> None:
        os.write(self.master, (line + "\n").encode())

    def answer(self, scene: str) -> None:
        """At the next prompt: put `scene` in front of the simulated camera, then Enter."""
        self.wait_for(r">>> ")
        self.wait_for(r"\? ")
        self.type(f"scene {scene}")
        self.wait_for(rf"simulator: scene {re.escape(scene)}: ok")
        self.type("")

    def finish(self, timeout_s: float = 300.0) -> tuple[int, str]:
        out, _ = self.proc.communicate(timeout=timeout_s)
        self._reader.join(timeout=5)
        os.close(self.master)
        return self.proc.returncode, out
