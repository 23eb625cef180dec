"""Running `btfrig serve` as a real process for the daemon's tests."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

TOKEN = "test-token-0123456789abcdef"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ServedDaemon:
    """`btfrig serve --device sim` on a free port; stop() sends SIGTERM and returns its output."""

    def __init__(self, data: Path, *, rig: Path | None = None, firmware: Path | None = None,
                 extra: list[str] | None = None, token: str | None = TOKEN, cwd: Path | None = None) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data = data
        env = dict(os.environ)
        env.pop("BTFRIG_TOKEN", None)
        if token:
            env["BTFRIG_TOKEN"] = token
        argv = [sys.executable, "-m", "btfrig.cli", "serve", "--device", "sim", "--data", str(data),
                "--port", str(self.port), *(["--rig", str(rig)] if rig else []),
                *(["--firmware", str(firmware)] if firmware else []), *(extra or [])]
        self.log = data.parent / f"serve-{self.port}.log"
        self._log = open(self.log, "w")
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT, env=env, text=True, cwd=cwd)
        deadline = time.monotonic() + 240  # generous: CI may share its two cores
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise RuntimeError(f"btfrig serve exited: {self.log.read_text()}")
            try:
                if httpx.get(self.url + "/api/health", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                time.sleep(0.2)
        self.stop()
        raise RuntimeError(f"btfrig serve did not answer within 240 s: {self.log.read_text()}")

    def stop(self, timeout_s: float = 120) -> str:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.log.read_text()
