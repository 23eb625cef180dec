"""The daemon's parts that need no rig: the token file, path containment, the event hub."""

from __future__ import annotations

import asyncio
import os
import stat
import threading
from pathlib import Path

import pytest
from fastapi import HTTPException

from btfrig.daemon.auth import TOKEN_ENV, TokenGuard, load_or_create_token
from btfrig.daemon.event_hub import EventHub
from btfrig.daemon.files import check_name, inside


def test_the_token_file_is_created_once_with_mode_0600(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.delenv(TOKEN_ENV, raising=False)
    path = tmp_path / "state" / ".token"
    token, created = load_or_create_token(path)
    assert created and len(token) >= 32
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    again, created_again = load_or_create_token(path)
    assert again == token and not created_again
    monkeypatch.setenv(TOKEN_ENV, "from-the-environment")
    assert load_or_create_token(path) == ("from-the-environment", False)


def test_the_guard_wants_the_exact_token(tmp_path: Path) -> None:
    from starlette.requests import Request

    guard = TokenGuard("s3cret")

    def request(auth: str | None, host: str = "127.0.0.1") -> Request:
        headers = [(b"authorization", auth.encode())] if auth is not None else []
        return Request({"type": "http", "headers": headers, "client": (host, 1234), "method": "GET", "path": "/"})

    guard.require_token(request("Bearer s3cret"))
    for bad in (None, "Bearer s3cre", "Bearer s3cret2", "Basic s3cret", "s3cret", "Bearer "):
        with pytest.raises(HTTPException) as e:
            guard.require_token(request(bad))
        assert e.value.status_code == 401
    guard.local_reads(request(None, "127.0.0.1"))
    guard.local_reads(request(None, "::1"))
    with pytest.raises(HTTPException):
        guard.local_reads(request(None, "192.0.2.7"))  # reads from elsewhere need the token too
    guard.local_reads(request("Bearer s3cret", "192.0.2.7"))


def test_nothing_outside_the_data_folder_is_reachable(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (data / "ds1" / "raw").mkdir(parents=True)
    (data / "ds1" / "raw" / "a.dng").write_bytes(b"x")
    secret = tmp_path / "secret.txt"
    secret.write_text("no")
    (data / "ds1" / "link").symlink_to(secret)
    (data / "ds1" / "dirlink").symlink_to(tmp_path)
    assert inside(data, "ds1", "raw", "a.dng") == (data / "ds1" / "raw" / "a.dng").resolve()
    for parts in (("ds1", "..", "..", "secret.txt"), ("ds1", "link"), ("ds1", "dirlink", "secret.txt"),
                  (str(secret),), ("ds1", str(secret)), ("ds1", "raw"), ("ds1", "missing")):
        with pytest.raises(HTTPException) as e:
            inside(data, *parts)
        assert e.value.status_code == 404, parts
    for name in ("..", ".hidden", "a/b", "a\\b", "", "x" * 200):
        with pytest.raises(HTTPException):
            check_name(name)
    assert check_name("20261216-btf-a") == "20261216-btf-a"


def test_followers_get_every_event_in_order_and_resume_after_an_id() -> None:
    hub = EventHub()
    for k in range(5):
        hub.publish({"type": "early", "k": k})

    async def follow(after: int, n: int) -> list[int]:
        got = []
        async for ev in hub.follow(after):
            got.append(ev["id"])
            if len(got) == n:
                return got
        return got

    async def main() -> tuple[list[int], list[int]]:
        a = asyncio.create_task(follow(0, 205))
        b = asyncio.create_task(follow(3, 202))
        await asyncio.sleep(0.05)
        publisher = threading.Thread(target=lambda: [hub.publish({"type": "late", "k": k}) for k in range(200)])
        publisher.start()
        result = await asyncio.wait_for(asyncio.gather(a, b), timeout=20)
        publisher.join()
        return result

    all_ids, resumed = asyncio.run(main())
    assert all_ids == list(range(1, 206))
    assert resumed == list(range(4, 206))
    assert hub.last_id == 205 and [e["id"] for e in hub.since(203)] == [204, 205]


def test_the_hub_keeps_a_bounded_history() -> None:
    hub = EventHub(keep=10)
    for k in range(25):
        hub.publish({"type": "x", "k": k})
    assert hub.last_id == 25
    assert [e["k"] for e in hub.since(0)] == list(range(15, 25))
