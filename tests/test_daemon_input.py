"""What a REST client may name: schemes (named, or sent in the request, never a file on
the daemon's machine) and names (one rule for sessions, calibrations and every route)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import httpx
import pytest

from tests.daemon_proc import TOKEN, ServedDaemon

SECRET = "hunter2-secret-value"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    root = tmp_path_factory.mktemp("input")
    cwd = root / "cwd"  # the daemon's working directory, with what a lab PC keeps there
    cwd.mkdir()
    for name in ("secret.yaml", "secret"):
        (cwd / name).write_text(f"name: [{SECRET}]\nrings: [{{theta: 0, phi_count: 1}}]\n")
    for name in ("pipe", "pipe.yaml"):
        os.mkfifo(cwd / name)  # reading one waits for a writer that never comes
    served = ServedDaemon(root / "data", cwd=cwd)
    yield served
    log = served.stop()
    assert "Traceback" not in log, log[-4000:]


def post(daemon, path: str, body: dict, timeout: float = 120) -> httpx.Response:
    return httpx.post(daemon.url + path, json=body, headers=AUTH, timeout=timeout)


@pytest.mark.parametrize("scheme", ["secret.yaml:filipA", "secret:filipA", "filipA:secret.yaml", "secret.yaml"])
def test_a_scheme_never_reads_a_file_of_the_daemon(daemon, scheme: str) -> None:
    r = post(daemon, "/api/plans", {"scheme": scheme})
    assert r.status_code == 422, r.text
    assert SECRET not in r.text and "hunter2" not in r.text, r.text
    assert "unknown" in r.text and "sent with the request" in r.text, r.text  # says what a scheme may be


def test_a_fifo_in_the_working_directory_hangs_nothing(daemon) -> None:
    answers: dict[str, int] = {}

    def ask(scheme: str) -> None:
        answers[scheme] = post(daemon, "/api/plans", {"scheme": scheme}, timeout=60).status_code

    askers = [threading.Thread(target=ask, args=(s,)) for s in ("pipe.yaml:filipA", "pipe:filipA")]
    for t in askers:
        t.start()
    for t in askers:
        t.join(timeout=90)
    assert answers == {"pipe.yaml:filipA": 422, "pipe:filipA": 422}
    # The plan lock is free: a named plan is made at once after them.
    assert post(daemon, "/api/plans", {"scheme": "filipA:filipB"}, timeout=60).status_code == 201


def test_a_scheme_sent_in_the_request_is_planned(daemon) -> None:
    mine = {"name": "two views", "directions": [{"theta": 0, "phi": 0}, {"theta": 40, "phi": 90}]}
    r = post(daemon, "/api/plans", {"scheme": "filipA:mine", "schemes": {"mine": mine}})
    assert r.status_code == 201, r.text
    plan = httpx.get(f"{daemon.url}/api/plans/{r.json()['id']}", timeout=30).json()
    views = {tuple(round(v) for v in c["view"]) for c in plan["captures"]}
    assert len(views) == 2 and plan["summary"]["captures"] + plan["summary"]["skipped"] == 11 * 2
    # Another body under the same name is another plan, not the first one found again.
    other = post(daemon, "/api/plans", {"scheme": "filipA:mine",
                                        "schemes": {"mine": {**mine, "directions": mine["directions"][:1]}}})
    assert other.status_code == 201 and other.json()["id"] != r.json()["id"]


@pytest.mark.parametrize("body,field", [
    ({"scheme": "filipA:mine", "schemes": {"mine": {"name": "m", "directions": [{"theta": 95, "phi": 0}]}}},
     "schemes.mine.directions.0.theta"),
    ({"scheme": "filipA:mine", "schemes": {"mine": {"name": "m"}}}, "schemes.mine"),
    ({"scheme": "filipA:filipB", "schemes": {"mine": {"name": "m", "rings": [{"theta": 0, "phi_count": 1}]}}}, ""),
    ({"scheme": "filipA:filipB", "schemes": {"filipB": {"name": "m", "rings": [{"theta": 0, "phi_count": 1}]}}}, ""),
])
def test_a_bad_scheme_body_is_422_naming_what(daemon, body: dict, field: str) -> None:
    r = post(daemon, "/api/plans", body)
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert any(e["field"].startswith(field) for e in detail), detail
    assert "schemes" in r.text


@pytest.fixture(scope="module")
def plan_id(daemon) -> str:
    r = post(daemon, "/api/plans", {"scheme": "btf-a"})
    assert r.status_code == 201, r.text
    return r.json()["id"]


@pytest.mark.parametrize("name", ["a..b", "current", "plans", "calibrations", "CURRENT", ".hidden", "dot.",
                                  "a/b", "x" * 65, ""])
def test_a_name_no_route_can_carry_is_refused_when_made(daemon, plan_id: str, name: str) -> None:
    r = post(daemon, "/api/sessions", {"plan_id": plan_id, "name": name})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["field"] == "name"
    r = post(daemon, "/api/calibrations", {"kind": "dark", "name": name})
    assert r.status_code == 422, r.text
    assert name not in [p for p in httpx.get(daemon.url + "/api/sessions").json()]


def test_a_name_accepted_is_found_by_every_route(daemon, plan_id: str) -> None:
    r = post(daemon, "/api/sessions", {"plan_id": plan_id, "name": "velvet.01_b-2"})
    assert r.status_code == 201, r.text
    state = httpx.get(daemon.url + "/api/sessions/velvet.01_b-2", timeout=30)
    assert state.status_code == 200 and state.json()["state"] == "created"
    # The route word still means the route.
    assert "session" in httpx.get(daemon.url + "/api/sessions/current", timeout=30).json()
