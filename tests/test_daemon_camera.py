"""`btfrig serve --device sim --camera gphoto2`: `GET /api/camera` runs the camera check
through libgphoto2 (the simulated camera's card, Directory Browse driver), and a session
does not start while the check refuses the camera."""

from __future__ import annotations

import json
from pathlib import Path

import httpx
import pytest

pytest.importorskip("gphoto2", reason="python-gphoto2 is a dev dependency (pyproject.toml)")

from btfrig.camera.connection import CONFIG_FILE  # noqa: E402
from btfrig.daemon.client import DaemonClient, DaemonError  # noqa: E402
from btfrig.session.device import CARD_DIR  # noqa: E402
from tests.daemon_proc import TOKEN, ServedDaemon  # noqa: E402
from tests.simrun import quick_rig  # noqa: E402


@pytest.fixture(scope="module")
def daemon(tmp_path_factory, rig_path: Path):
    root = tmp_path_factory.mktemp("daemon-camera")
    served = ServedDaemon(root / "data", rig=quick_rig(rig_path, root), extra=["--camera", "gphoto2"])
    yield served
    served.stop()


def camera(daemon) -> dict:
    reply = httpx.get(daemon.url + "/api/camera", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=60)
    assert reply.status_code == 200, reply.text
    return reply.json()


def test_the_page_shows_the_camera_check_and_what_to_change(daemon):
    import shutil

    from playwright.sync_api import sync_playwright

    chromium = shutil.which("chromium") or "/usr/bin/chromium"
    menu = daemon.data / CARD_DIR / CONFIG_FILE
    good = menu.read_text()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox", "--disable-gpu"])
        try:
            pg = browser.new_page()
            pg.goto(f"{daemon.url}/#token={TOKEN}")
            pg.wait_for_function("document.getElementById('camera-state').textContent === 'ok'", timeout=60_000)
            assert "Directory Browse" in pg.locator("#camera-model").inner_text()
            menu.write_text(json.dumps({**json.loads(good), "focusmode": "AF-S"}))  # autofocus on
            pg.click("#btn-camera")
            pg.wait_for_function("document.getElementById('camera-state').textContent === 'refused'", timeout=60_000)
            refusal = pg.locator("#camera-check li.refuse").inner_text()
            assert "focus mode is AF-S" in refusal and "focus-mode selector" in refusal
        finally:
            browser.close()
            menu.write_text(good)


def test_the_camera_check_over_rest_and_a_refused_camera_keeps_the_session_from_starting(daemon):
    status = camera(daemon)
    assert status["configured"] and status["error"] is None, status
    assert status["model"] == "Directory Browse" and status["trigger"] == "firmware-ir"
    assert status["refused"] is False and {i["key"] for i in status["check"]} >= {"exposure_program", "iso", "card"}

    menu = daemon.data / CARD_DIR / CONFIG_FILE
    values = json.loads(menu.read_text())
    menu.write_text(json.dumps({**values, "imagequality": "JPEG Fine"}))  # the technician's mistake
    status = camera(daemon)
    assert status["refused"] is True
    assert [i["key"] for i in status["check"] if i["level"] == "refuse"] == ["image_quality"]

    with DaemonClient(daemon.url, token=TOKEN, timeout_s=120) as client:
        plan = client.create_plan("filipA:filipA")
        session = client.create_session(plan["id"], name="refused-camera")
        with pytest.raises(DaemonError) as refused:
            client.start(session["id"])
    assert refused.value.status == 409 and "NEF (RAW)" in str(refused.value.detail)
    assert not (daemon.data / "refused-camera" / "journal.jsonl").exists()  # nothing ran, nothing moved
