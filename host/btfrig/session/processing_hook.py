"""Processing while the session captures: each stored frame handed on to the pipeline.

`btfrig session run|resume --process [--calibration DIR]` starts `btfrig process DATASET
--feed` in a child process (niced, so the capture loop keeps its CPU) and writes one line
to its stdin after each `frame_stored`; the child reads the session's journal (the
truth) on each line and processes what is stored and not yet done with that
calibration, exactly as `btfrig process --follow` does, then ends when its stdin closes
(the runner stops). Nothing here ever waits on the child during the capture: a line to
a pipe does not block, and a child that failed or died is recorded (`processing_failed`)
and the session goes on.

The child dies with the runner (PR_SET_PDEATHSIG), so a killed session leaves no second
writer of textures.zarr behind; the next run's child skips what the processing journal
says is done (same frame, same calibration) and redoes a capture whose chunk was written
but not journalled, so a kill loses and duplicates no texture.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Callable


def _child_setup() -> None:  # pragma: no cover - runs in the child before exec
    os.nice(10)
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except OSError:
        pass


class ProcessingHook:
    """The processing child of one run. `emit(kind, **details)` journals an event."""

    def __init__(self, dataset: Path, *, calibration: str | None, workers: int,
                 emit: Callable[..., object]) -> None:
        self.dataset = Path(dataset)
        self.calibration = calibration
        self.workers = max(1, int(workers))
        self._emit = emit
        self._proc: subprocess.Popen | None = None
        self._reader: threading.Thread | None = None
        self._summary: dict | None = None
        self._stderr: list[str] = []
        self._failed = False

    def start(self) -> None:
        argv = [sys.executable, "-m", "btfrig.cli", "process", str(self.dataset), "--feed",
                "--workers", str(self.workers)]
        if self.calibration:
            argv += ["--calibration", str(self.calibration)]
        try:
            self._proc = subprocess.Popen(argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                          stderr=subprocess.PIPE, text=True, bufsize=1, preexec_fn=_child_setup)
        except OSError as exc:
            self._fail(f"cannot start `btfrig process`: {exc}")
            return
        self._reader = threading.Thread(target=self._read, name="btfrig-processing", daemon=True)
        self._reader.start()
        threading.Thread(target=self._read_stderr, name="btfrig-processing-err", daemon=True).start()

    def _read(self) -> None:
        for line in self._proc.stdout:  # type: ignore[union-attr]
            try:
                msg = json.loads(line)
            except ValueError:
                continue
            if "calibration" in msg:
                self._emit("processing_started", calibration=msg["calibration"], pid=self._proc.pid,
                           workers=self.workers)
            elif "processed" in msg:
                self._summary = msg

    def _read_stderr(self) -> None:
        for line in self._proc.stderr:  # type: ignore[union-attr]
            self._stderr = (self._stderr + [line.rstrip()])[-5:]

    def stored(self) -> None:
        """A frame was stored: the child looks again (never blocks: one byte to a pipe)."""
        if self._proc is None or self._failed:
            return
        if self._proc.poll() is not None:
            return self._fail(self._exit_message())
        try:
            self._proc.stdin.write("\n")  # type: ignore[union-attr]
            self._proc.stdin.flush()  # type: ignore[union-attr]
        except (BrokenPipeError, OSError, ValueError):
            self._fail(self._exit_message())

    def finish(self) -> dict | None:
        """No more frames: the child processes what is stored and ends; returns its summary."""
        if self._proc is None:
            return None
        try:
            self._proc.stdin.close()  # type: ignore[union-attr]
        except (BrokenPipeError, OSError):
            pass
        self._proc.wait()
        if self._reader is not None:
            self._reader.join(timeout=5)
        if self._summary is None:
            self._fail(self._exit_message())
            return None
        self._emit("processing_done", **self._summary)
        return self._summary

    def _exit_message(self) -> str:
        code = self._proc.poll() if self._proc else None
        tail = " | ".join(s for s in self._stderr if s.strip())[-400:]
        return f"`btfrig process` exited (code {code}){': ' + tail if tail else ''}"

    def _fail(self, message: str) -> None:
        if not self._failed:
            self._failed = True
            self._emit("processing_failed", message=message)
