"""The study in the daemon and on the technician's page (Debian's chromium, Playwright):
POST /api/studies with its errors, progress on the event stream, the report's images,
the page's study card (side by side, wipe, flip, the VDP map over them) and the report
page opened from it with every image loaded."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import httpx
import pytest

from tests.daemon_proc import TOKEN, ServedDaemon
from tests.simrun import quick_rig
from tests.study_truth import write_dataset

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
AUTH = {"Authorization": f"Bearer {TOKEN}"}


@pytest.fixture(scope="module")
def served(tmp_path_factory):
    root = tmp_path_factory.mktemp("study-daemon")
    write_dataset(root / "data" / "prescan", size=64)
    write_dataset(root / "data" / "half-done", "filipA:filipA", size=16, processed=False)
    daemon = ServedDaemon(root / "data", rig=quick_rig(Path(__file__).resolve().parents[1] / "calibration" / "rigs"
                                                      / "azari2017.yaml", root))
    yield daemon
    daemon.stop()


def events_until(url: str, kind: str, study: str, timeout_s: float = 600) -> list[dict]:
    """Every study event from the daemon's stream until `kind` for `study` arrives."""
    seen = []
    with httpx.stream("GET", url + "/api/events", timeout=httpx.Timeout(timeout_s, connect=30)) as r:
        for line in r.iter_lines():
            if not line.startswith("data:"):
                continue
            event = json.loads(line[5:])
            if event.get("study") == study:
                seen.append(event)
                if event["type"] == kind:
                    return seen
    raise AssertionError(f"the stream ended before {kind} of {study}")


def test_a_study_over_rest_reports_progress_and_serves_its_report(served):
    url = served.url
    body = {"dataset": "prescan", "name": "rest", "resolution": [384, 256]}
    assert httpx.post(url + "/api/studies", json=body).status_code == 401
    missing = httpx.post(url + "/api/studies", json={**body, "dataset": "nothing"}, headers=AUTH)
    assert missing.status_code == 404 and "nothing" in missing.json()["detail"]
    bad = httpx.post(url + "/api/studies", json={**body, "resolution": [100, 100]}, headers=AUTH)
    assert bad.status_code == 422

    started = httpx.post(url + "/api/studies", json=body, headers=AUTH)
    assert started.status_code == 201, started.text
    assert started.json()["state"] == "running"
    events = events_until(url, "study_ended", "rest")
    steps = [e for e in events if e["type"] == "study_progress"]
    assert len(steps) >= 8 and steps[-1]["done"] == steps[-1]["total"]
    assert [e["done"] for e in steps] == sorted(e["done"] for e in steps)
    assert events[-1]["state"] == "done", events[-1]

    state = httpx.get(url + "/api/studies/rest").json()
    report = httpx.get(url + "/api/studies/rest/report").json()
    assert state["chosen"] == report["chosen"]["name"]
    assert [d["name"] for d in report["databases"]] == ["BTF", "BTF-A", "BTF-B", "BTF-C", "BTF-R"]
    png = httpx.get(url + f"/api/studies/rest/files/{report['images']['vdp']['BTF-A']}")
    assert png.status_code == 200 and png.content[:4] == b"\x89PNG"
    assert httpx.get(url + "/api/studies/rest/files/..%2Freport.json").status_code == 404
    again = httpx.post(url + "/api/studies", json=body, headers=AUTH)
    assert again.status_code == 409

    # a dataset with an unprocessed capture: the study fails with processing's one line
    half = httpx.post(url + "/api/studies", json={"dataset": "half-done", "name": "half"}, headers=AUTH)
    assert half.status_code == 201
    ended = events_until(url, "study_ended", "half")[-1]
    assert ended["state"] == "failed" and "unprocessed" in ended["error"]
    assert not (served.data / "studies" / "half").exists()


def test_the_page_starts_a_study_and_compares_its_renders(served):
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail("Debian's chromium is missing: scripts/install-system-packages.sh installs it", pytrace=False)
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox", "--disable-gpu"])
        try:
            pg = browser.new_page(viewport={"width": 1280, "height": 1400})
            pg.goto(f"{served.url}/#token={TOKEN}")
            pg.fill("#study-dataset", "prescan")
            pg.select_option("#study-frame", "480x270")
            pg.click("#btn-study")
            pg.wait_for_selector("#study-state.running", timeout=60_000)
            pg.wait_for_selector("#study-state.done", timeout=600_000)
            pg.wait_for_selector("#study-result:not([hidden])", timeout=60_000)
            loaded = "(ids) => ids.every((id) => { const i = document.getElementById(id); return i.complete && i.naturalWidth > 0; })"
            images = ["study-side-full", "study-side-reduced", "study-full", "study-reduced", "study-vdp"]
            pg.wait_for_function(f"({loaded})({json.dumps(images)})", timeout=60_000)
            assert pg.eval_on_selector("#study-full", "i => i.naturalWidth") == 480

            # wipe: the reduced render covers the frame right of the line
            pg.eval_on_selector("#study-wipe", "e => { e.value = 30; e.dispatchEvent(new Event('input')); }")
            assert pg.eval_on_selector("#study-reduced", "i => i.style.clipPath") == "inset(0px 0px 0px 30%)"
            # flip: all reduced, then all full
            pg.click("#study-flip")
            assert pg.get_attribute("#study-viewer", "data-showing") == "reduced"
            assert pg.eval_on_selector("#study-reduced", "i => i.style.clipPath") in ("inset(0px)", "inset(0px 0px 0px 0px)")
            pg.click("#study-flip")
            assert pg.get_attribute("#study-viewer", "data-showing") == "full"
            assert pg.eval_on_selector("#study-reduced", "i => i.style.clipPath") == "inset(0px 0px 0px 100%)"
            # the VDP map over them
            pg.eval_on_selector("#study-vdp-opacity", "e => { e.value = 60; e.dispatchEvent(new Event('input')); }")
            assert float(pg.eval_on_selector("#study-vdp", "i => getComputedStyle(i).opacity")) == pytest.approx(0.6)
            # another database: the reduced render and its map change
            before = pg.get_attribute("#study-vdp", "src")
            other = "BTF-B" if pg.input_value("#study-db") != "BTF-B" else "BTF-C"
            pg.select_option("#study-db", other)
            assert pg.get_attribute("#study-vdp", "src") != before and other.lower() in pg.get_attribute("#study-vdp", "src")
            pg.screenshot(path=str(served.data.parent / "study-card.png"), full_page=True)

            with pg.expect_popup() as popup:
                pg.click("#study-report")
            report = popup.value
            report.wait_for_load_state("load")
            count = report.eval_on_selector_all("img", "imgs => imgs.length")
            assert count >= 10
            assert report.eval_on_selector_all("img", "imgs => imgs.every((i) => i.complete && i.naturalWidth > 0)")
            assert "Chosen:" in report.inner_text(".verdict")
            report.screenshot(path=str(served.data.parent / "study-report.png"), full_page=True)
        finally:
            browser.close()
