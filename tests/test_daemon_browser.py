"""The technician's page in a real browser (Debian's chromium, driven by Playwright):
load it, start a session, watch progress move, pause, resume, and read a fault's message."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

from tests.daemon_proc import TOKEN, ServedDaemon
from tests.simrun import quick_rig

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


@pytest.fixture()
def page(tmp_path: Path, rig_path: Path):
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail("Debian's chromium is missing: scripts/install-system-packages.sh installs it", pytrace=False)
    served = ServedDaemon(tmp_path / "data", rig=quick_rig(rig_path, tmp_path))
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        try:
            pg = browser.new_page(viewport={"width": 1280, "height": 900})
            pg.goto(f"{served.url}/#token={TOKEN}")
            yield pg, served
        finally:
            browser.close()
            served.stop()


def number(pg, element_id: str) -> int:
    text = pg.locator(f"#{element_id}").inner_text().strip()
    return int(text) if text.isdigit() else -1


def test_start_watch_pause_resume_and_see_a_fault(page) -> None:
    pg, served = page
    pg.wait_for_selector("#link-state.online", timeout=60_000)
    pg.fill("#scheme", "btf-a")
    pg.click("#btn-start")
    pg.wait_for_selector("#session-state.running", timeout=120_000)
    pg.wait_for_function("Number(document.getElementById('done').textContent) >= 3", timeout=180_000)
    assert number(pg, "left") == 121 - number(pg, "done")
    # A direction turns "done" when all its captures are; while the first are shot, one is current.
    assert pg.locator("#hemi-view circle.current").count() == 1
    assert pg.locator("#hemi-light circle.current").count() == 1
    assert pg.locator("#hemi-view circle").count() > 3
    assert pg.locator("#thumb").get_attribute("src").endswith("/thumbnail.jpg")

    pg.click("#btn-pause")
    pg.wait_for_selector("#session-state.paused", timeout=120_000)
    held = number(pg, "done")
    pg.wait_for_timeout(3000)
    assert number(pg, "done") == held  # paused means no capture moves on
    pg.click("#btn-resume")
    pg.wait_for_selector("#session-state.running", timeout=60_000)
    pg.wait_for_function(f"Number(document.getElementById('done').textContent) > {held}", timeout=180_000)

    # Pull the cable: the simulated board's process dies under the session.
    sims = subprocess.run(["pgrep", "-f", "-P", str(served.proc.pid), "sim serve"], capture_output=True, text=True)
    for pid in sims.stdout.split():
        os.kill(int(pid), signal.SIGKILL)
    pg.wait_for_selector("#fault:not([hidden])", timeout=120_000)
    assert pg.locator("#fault-message").inner_text().strip()
    assert "reconnect" in pg.locator("#fault-action").inner_text()
    pg.screenshot(path=str(served.data.parent / "page-fault.png"))


def test_a_calibration_prompt_is_confirmed_on_the_page(page) -> None:
    import httpx

    pg, served = page
    pg.wait_for_selector("#link-state.online", timeout=60_000)
    pg.select_option("#calibration-kind", "dark")
    pg.fill("#calibration-name", "web")
    pg.click("#btn-calibrate")
    pg.wait_for_selector("#calibration-state.running", timeout=60_000)
    pg.wait_for_selector("#prompt:not([hidden])", timeout=120_000)
    assert "lens cap" in pg.locator("#prompt-message").inner_text()
    # The technician's hands: on the simulator, the cap goes on by the scene command.
    httpx.post(f"{served.url}/api/sim/scene", json={"scene": "dark"}, headers={"Authorization": f"Bearer {TOKEN}"},
               timeout=30).raise_for_status()
    pg.click("#prompt-confirm")
    pg.wait_for_selector("#prompt", state="hidden", timeout=60_000)
    pg.wait_for_selector("#calibration-state.done", timeout=180_000)
    result = pg.locator("#calibration-result").inner_text()
    assert "hot_pixels" in result and "frames 4" in result, result
    assert (served.data / "calibrations" / "web" / "dark.npz").exists()
