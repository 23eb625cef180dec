"""The REST API fuzzed from its own OpenAPI schema by schemathesis (its command line, as a
lab would run it), against a daemon on the twin: no 500, no response outside the schema;
and the token and the data folder hold against hostile requests."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

from tests.daemon_proc import TOKEN, ServedDaemon


@pytest.fixture(scope="module")
def daemon(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    served = ServedDaemon(root / "data")
    yield served
    served.stop()


def test_schemathesis_finds_no_server_error_and_no_schema_violation(daemon, tmp_path: Path) -> None:
    schemathesis = Path(sys.executable).with_name("schemathesis")
    argv = [str(schemathesis), "run", f"{daemon.url}/api/openapi.json",
            "--checks", "not_a_server_error,status_code_conformance,content_type_conformance,"
                        "response_schema_conformance",
            "--max-examples", os.environ.get("BTFRIG_FUZZ_EXAMPLES", "25"),
            "--exclude-path", "/api/events",  # an endless stream; its own tests cover it
            # The simulated rig's faults (a board reset, a garbled serial line) would slow every
            # later bench call of the run; tests/test_daemon_frames.py uses it as meant.
            "--exclude-path", "/api/sim/fault",
            "--header", f"Authorization: Bearer {TOKEN}",
            "--request-timeout", "120", "--workers", "1", "--seed", "1",
            "--phases", "examples,coverage,fuzzing", "--max-time", "150"]
    run = subprocess.run(argv, capture_output=True, text=True, timeout=600, cwd=tmp_path)  # its .schemathesis/ cache
    out = run.stdout + run.stderr
    assert run.returncode == 0, out[-6000:]
    log = daemon.log.read_text()
    assert "Traceback" not in log, log[-4000:]


MUTATING = [("post", "/api/rig/home", None), ("post", "/api/rig/move", {"degrees": {"S1": 1}}),
            ("post", "/api/rig/shutter", None), ("post", "/api/rig/light", {"on": True}),
            ("post", "/api/plans", {"scheme": "btf-a"}), ("post", "/api/sessions", {"plan_id": "x"}),
            ("post", "/api/sessions/x/start", None), ("post", "/api/sessions/x/pause", None),
            ("post", "/api/sessions/x/resume", None), ("post", "/api/sessions/x/abort", None),
            ("post", "/api/prompts/x/confirm", None), ("post", "/api/calibrations", {"kind": "dark"}),
            ("post", "/api/calibrations/x/abort", None), ("post", "/api/sim/scene", {"scene": "dark"}),
            ("post", "/api/sim/fault", {"fault": "stall X 0"}), ("post", "/api/studies", {"dataset": "x"})]


@pytest.mark.parametrize("method,path,body", MUTATING)
def test_no_mutating_call_works_without_the_token(daemon, method: str, path: str, body) -> None:
    for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Basic {TOKEN}"},
                    {"Authorization": f"Bearer {TOKEN}x"}):
        r = httpx.request(method, daemon.url + path, json=body, headers=headers, timeout=30)
        assert r.status_code == 401, (path, headers, r.status_code, r.text)
    # Every mutating route of the schema is in this list.
    schema = httpx.get(daemon.url + "/api/openapi.json").json()
    posts = {p for p, ops in schema["paths"].items() if "post" in ops}
    listed = {p.replace("/x/", "/{session_id}/").replace("prompts/{session_id}", "prompts/{prompt_id}")
              .replace("calibrations/{session_id}", "calibrations/{calibration_id}") for _, p, _ in MUTATING}
    assert posts <= listed, posts - listed


def test_no_request_reads_a_file_outside_data(daemon, tmp_path: Path) -> None:
    outside = tmp_path / "outside.txt"
    outside.write_text("private")
    ds = daemon.data / "ds"
    ds.mkdir(exist_ok=True)
    (ds / "inside.txt").write_text("fine")
    (ds / "escape").symlink_to(outside)
    (ds / "up").symlink_to(tmp_path)
    assert httpx.get(f"{daemon.url}/api/datasets/ds/files/inside.txt").text == "fine"
    attempts = ["/api/datasets/ds/files/../../outside.txt", "/api/datasets/ds/files/%2e%2e/%2e%2e/outside.txt",
                "/api/datasets/ds/files/..%2f..%2foutside.txt", "/api/datasets/ds/files/%2e%2e%2f.token",
                f"/api/datasets/ds/files/{outside}", f"/api/datasets/ds/files//{outside}",
                f"/api/datasets/ds/files/%2F{str(outside).lstrip('/').replace('/', '%2F')}",
                "/api/datasets/ds/files/escape", "/api/datasets/ds/files/up/outside.txt",
                "/api/datasets/..%2f..%2fetc/files/passwd", "/api/datasets/%2e%2e/files/.token",
                "/api/datasets/ds/files/..%5c..%5coutside.txt", "/api/datasets/ds/files/%252e%252e/outside.txt",
                "/api/datasets/ds/frames/0", "/api/datasets/.token/manifest"]
    with httpx.Client(base_url=daemon.url) as raw:
        for path in attempts:
            r = raw.send(raw.build_request("GET", path))  # sent as written, not normalised
            assert r.status_code in (404, 422), (path, r.status_code)
            assert "private" not in r.text and TOKEN not in r.text, path


def test_cross_origin_calls_get_no_cors_grant(daemon) -> None:
    r = httpx.options(daemon.url + "/api/rig/home", headers={"Origin": "http://evil.example",
                                                              "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in {k.lower() for k in r.headers}
