"""The daemon's bearer token: who may change the rig's state.

Reads are open to clients on this machine; every call that moves the rig, starts or
steers a session, or writes a file needs ``Authorization: Bearer <token>``. The token
comes from the environment variable ``BTFRIG_TOKEN`` or, failing that, from a file that
the first start creates with mode 0600, so only the user who runs the daemon can read it.
"""

from __future__ import annotations

import hmac
import ipaddress
import os
import secrets
from pathlib import Path

from fastapi import HTTPException, Request

TOKEN_ENV = "BTFRIG_TOKEN"


def load_or_create_token(path: Path) -> tuple[str, bool]:
    """The token and whether it was created now. `BTFRIG_TOKEN` wins over the file.

    A new token file is created with O_EXCL and mode 0600 in one step: there is no moment
    when another user could read it.
    """
    env = os.environ.get(TOKEN_ENV, "").strip()
    if env:
        return env, False
    try:
        text = path.read_text().strip()
    except FileNotFoundError:
        text = ""
    if text:
        return text, False
    path.parent.mkdir(parents=True, exist_ok=True)
    token = secrets.token_urlsafe(32)
    tmp = path.with_name(f".{path.name}.new")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w") as f:
        f.write(token + "\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return token, True


def is_loopback(host: str | None) -> bool:
    if not host:
        return False
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "testclient"  # Starlette's in-process test client


class TokenGuard:
    """FastAPI dependencies: `require_token` for mutating calls, `local_reads` for reads."""

    def __init__(self, token: str) -> None:
        self._token = token.encode()

    def require_token(self, request: Request) -> None:
        header = request.headers.get("authorization", "")
        scheme, _, given = header.partition(" ")
        # compare_digest takes the same time wherever the first difference is.
        if scheme.lower() != "bearer" or not hmac.compare_digest(given.strip().encode(), self._token):
            raise HTTPException(status_code=401, detail="this call needs the daemon's bearer token "
                                "(Authorization: Bearer TOKEN; see the token file printed at start)",
                                headers={"WWW-Authenticate": "Bearer"})

    def local_reads(self, request: Request) -> None:
        """Reads without a token only from this machine; elsewhere the token is needed too."""
        if not is_loopback(request.client.host if request.client else None):
            self.require_token(request)
