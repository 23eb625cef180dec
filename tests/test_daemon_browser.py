"""The technician's page in a real browser (Debian's chromium, driven by Playwright):
load it, start a session, watch progress move and the last frame show, pause, resume, and
read a fault's message; its cards hold their controls at a lab PC's width; after a daemon
restart it offers the unfinished session and resumes it."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import threading
from pathlib import Path

import httpx
import pytest

from btfrig.daemon.client import DaemonClient
from tests.daemon_proc import TOKEN, ServedDaemon
from tests.simrun import quick_rig

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"


@pytest.fixture()
def browser():
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail("Debian's chromium is missing: scripts/install-system-packages.sh installs it", pytrace=False)
    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        try:
            yield b
        finally:
            b.close()


@pytest.fixture()
def page(browser, tmp_path: Path, rig_path: Path):
    served = ServedDaemon(tmp_path / "data", rig=quick_rig(rig_path, tmp_path))
    try:
        pg = browser.new_page(viewport={"width": 1280, "height": 900})
        pg.goto(f"{served.url}/#token={TOKEN}")
        yield pg, served
    finally:
        served.stop()


THUMB_SHOWN = "(() => { const t = document.getElementById('thumb'); return t.complete && t.naturalWidth > 0; })()"


def number(pg, element_id: str) -> int:
    text = pg.locator(f"#{element_id}").inner_text().strip()
    return int(text) if text.isdigit() else -1


def probe_thumbnails(url: str, count: int, statuses: list[int]) -> None:
    """The page's view of a frame: its thumbnail asked for the moment the frame is stored."""
    with DaemonClient(url, timeout_s=120) as c:
        for ev in c.events(last_event_id=0, timeout_s=600):
            if ev.get("type") == "frame_stored" and ev.get("shot", "").startswith("capture:"):
                thumb = c.http.get(f"/api/datasets/{ev['session']}/frames/{ev['capture']}/thumbnail.jpg")
                statuses.append(thumb.status_code if thumb.content[:2] == b"\xff\xd8" else -thumb.status_code)
                if len(statuses) >= count:
                    return


def test_start_watch_pause_resume_and_see_a_fault(page) -> None:
    pg, served = page
    pg.wait_for_selector("#link-state.online", timeout=60_000)
    statuses: list[int] = []
    prober = threading.Thread(target=probe_thumbnails, args=(served.url, 4, statuses), daemon=True)
    prober.start()
    pg.fill("#scheme", "btf-a")
    pg.click("#btn-start")
    pg.wait_for_selector("#session-state.running", timeout=120_000)
    pg.wait_for_function("Number(document.getElementById('done').textContent) >= 3", timeout=180_000)
    assert number(pg, "left") == 121 - number(pg, "done")
    # A direction turns "done" when all its captures are; while the first are shot, one is current.
    assert pg.locator("#hemi-view circle.current").count() == 1
    assert pg.locator("#hemi-light circle.current").count() == 1
    assert pg.locator("#hemi-view circle").count() > 3
    assert "/thumbnail.jpg" in pg.locator("#thumb").get_attribute("src")
    # The last frame is a picture while frames keep coming (its URL is good as soon as the
    # frame is stored, and a failed load is retried).
    pg.wait_for_function(THUMB_SHOWN, timeout=60_000)
    prober.join(timeout=120)
    assert statuses == [200] * 4  # a JPEG as soon as the frame is stored, not once the manifest says so

    pg.click("#btn-pause")
    pg.wait_for_selector("#session-state.paused", timeout=120_000)
    held = number(pg, "done")
    pg.wait_for_timeout(3000)
    assert number(pg, "done") == held  # paused means no capture moves on
    # Paused: the picture is the last frame stored, and it shows.
    last = httpx.get(f"{served.url}/api/sessions/current", timeout=30).json()["session"]["last_frame_capture"]
    pg.wait_for_function(f"document.getElementById('thumb').src.includes('/frames/{last}/') && {THUMB_SHOWN}",
                         timeout=30_000)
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


def outside_its_card(pg) -> list[str]:
    """Every control (button, input, select) whose box is not inside its card's box."""
    return pg.evaluate("""() => [...document.querySelectorAll('.card')].flatMap((card) => {
        const c = card.getBoundingClientRect();
        return [...card.querySelectorAll('button, input, select')].filter((el) => {
            const b = el.getBoundingClientRect();
            return b.width > 0 && (b.left < c.left || b.right > c.right || b.top < c.top || b.bottom > c.bottom);
        }).map((el) => `${card.id || card.querySelector('h2').textContent}: #${el.id}`);
    })""")


def test_every_control_stays_inside_its_card(page) -> None:
    pg, served = page
    pg.wait_for_selector("#link-state.online", timeout=60_000)
    for width in (1400, 1280, 1024, 700, 390):  # lab PCs, a laptop, a tablet, a phone
        pg.set_viewport_size({"width": width, "height": 900})
        assert pg.locator("#btn-calibration-abort").is_visible()
        assert outside_its_card(pg) == [], width


def test_after_a_restart_the_page_offers_the_unfinished_session(browser, tmp_path: Path, rig_path: Path) -> None:
    rig, data = quick_rig(rig_path, tmp_path), tmp_path / "data"
    first = ServedDaemon(data, rig=rig)
    try:
        with DaemonClient(first.url, token=TOKEN, timeout_s=120) as c:
            c.create_session(c.create_plan("btf-a")["id"], name="left-over")
            c.start("left-over")
            for ev in c.events(last_event_id=0, timeout_s=600):
                if ev.get("type") == "frame_stored" and ev.get("shot", "").startswith("capture:"):
                    break
    finally:
        first.stop()  # SIGTERM: the session is suspended, its dataset resumable

    second = ServedDaemon(data, rig=rig)
    try:
        pg = browser.new_page(viewport={"width": 1400, "height": 900})
        pg.goto(f"{second.url}/#token={TOKEN}")
        pg.wait_for_function("document.getElementById('session-id').textContent === 'left-over'", timeout=60_000)
        assert pg.locator("#session-state").inner_text() in ("suspended", "interrupted")
        assert pg.locator("#resumable").input_value() == "left-over"
        assert number(pg, "done") >= 1 and number(pg, "left") == 121 - number(pg, "done")
        pg.wait_for_function(THUMB_SHOWN, timeout=60_000)  # its last frame, from the dataset
        pg.wait_for_selector("#btn-resume:enabled", timeout=30_000)
        pg.click("#btn-resume")
        pg.wait_for_selector("#session-state.running", timeout=120_000)
        assert pg.locator("#resumable-row").is_hidden()  # live now: nothing else to offer
    finally:
        second.stop()
