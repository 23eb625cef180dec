"""OctoPrint, headless and offline, for the OctoPrint test: a generated base folder
(first-run wizard done, one admin user with an API key, /dev/pts ports listed, the
plugins that reach the network disabled) and a small REST client on urllib."""

from __future__ import annotations

import http.client
import json
import os
import secrets
import socket
import subprocess
import time
import urllib.error
import urllib.request
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
OCTOPRINT_VENV = REPO / "build" / "octoprint-venv"
# Bundled plugins that reach the network (news feeds, update and plugin repository
# checks, usage tracking, error reporting, zeroconf/SSDP announcements) or that check
# for a Raspberry Pi, Python's end of life list); none is needed to drive a printer.
OFFLINE_DISABLED = ["announcements", "tracking", "errortracking", "softwareupdate", "pluginmanager",
                    "discovery", "pi_support", "achievements", "backup", "corewizard", "virtual_printer",
                    "health_check"]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def write_basedir(basedir: Path, api_key: str) -> None:
    """The configuration OctoPrint would otherwise ask for in its first-run wizard."""
    basedir.mkdir(parents=True, exist_ok=True)
    config = {
        "server": {"firstRun": False, "onlineCheck": {"enabled": False},
                   "pluginBlacklist": {"enabled": False}, "pythonEolCheck": {"enabled": False}},
        "accessControl": {"salt": secrets.token_hex(16)},
        "serial": {"additionalPorts": ["/dev/pts/*"], "autoconnect": False},
        "plugins": {"_disabled": OFFLINE_DISABLED},
    }
    users = {"_version": 2,
             "btfrig": {"password": "$argon2id$no-password-login", "active": True, "groups": ["admins", "users"],
                        "permissions": [], "apikey": api_key, "settings": {}}}
    (basedir / "config.yaml").write_text(yaml.safe_dump(config))
    (basedir / "users.yaml").write_text(yaml.safe_dump(users))


class OctoPrint:
    """A running `octoprint serve` on 127.0.0.1 with a fresh base folder."""

    def __init__(self, basedir: Path, *, venv: Path = OCTOPRINT_VENV, start_timeout_s: float = 180.0) -> None:
        exe = venv / "bin" / "octoprint"
        if not exe.exists():
            raise FileNotFoundError(f"{exe} is missing: run scripts/install-octoprint.sh")
        self.api_key = secrets.token_hex(16)
        self.basedir = basedir
        write_basedir(basedir, self.api_key)
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self._log = open(basedir / "stdout.txt", "w")
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        # --iknowwhatimdoing: CI machines run as root, which OctoPrint otherwise refuses.
        self._proc = subprocess.Popen([str(exe), "serve", "--iknowwhatimdoing", "--basedir", str(basedir), "--host", "127.0.0.1",
                                       "--port", str(self.port)], stdout=self._log, stderr=subprocess.STDOUT,
                                      env=env)
        deadline = time.monotonic() + start_timeout_s
        while True:
            if self._proc.poll() is not None:
                raise RuntimeError(f"octoprint exited with {self._proc.returncode}: {self.log_tail()}")
            try:
                self.get("/api/version")
                return
            except (urllib.error.URLError, http.client.HTTPException, OSError):
                if time.monotonic() > deadline:
                    self.stop()
                    raise TimeoutError(f"octoprint did not answer within {start_timeout_s:g} s: {self.log_tail()}")
                time.sleep(0.5)

    def log_tail(self, n: int = 30) -> str:
        path = self.basedir / "logs" / "octoprint.log"
        text = path.read_text(errors="replace") if path.exists() else (self.basedir / "stdout.txt").read_text()
        return "\n".join(text.splitlines()[-n:])

    def _request(self, method: str, path: str, body: bytes | None = None, content_type: str | None = None):
        req = urllib.request.Request(self.url + path, data=body, method=method,
                                     headers={"X-Api-Key": self.api_key, **({"Content-Type": content_type} if content_type else {})})
        with urllib.request.urlopen(req, timeout=30) as resp:
            data = resp.read()
            return resp.status, (json.loads(data) if data and resp.headers.get_content_type() == "application/json" else None)

    def get(self, path: str):
        return self._request("GET", path)[1]

    def post(self, path: str, payload: dict) -> int:
        return self._request("POST", path, json.dumps(payload).encode(), "application/json")[0]

    def upload(self, name: str, text: str, *, print_it: bool) -> int:
        boundary = secrets.token_hex(12)
        parts = [(f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="{name}"\r\n'
                  "Content-Type: application/octet-stream\r\n\r\n").encode() + text.encode() + b"\r\n"]
        for key, value in (("select", "true"), ("print", "true" if print_it else "false")):
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{key}"\r\n\r\n{value}\r\n'.encode())
        body = b"".join(parts) + f"--{boundary}--\r\n".encode()
        return self._request("POST", "/api/files/local", body, f"multipart/form-data; boundary={boundary}")[0]

    def state(self) -> str:
        return self.get("/api/connection")["current"]["state"]

    def stop(self) -> None:
        if self._proc.poll() is None:
            self._proc.terminate()
            try:
                self._proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self._proc.kill()
                self._proc.wait()
        self._log.close()
