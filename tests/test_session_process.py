"""Processing while the session captures (`btfrig session run|resume --process`): the
runner hands each stored frame to the pipeline in a niced child process; the session
ends with every capture in textures.zarr and the manifest naming the calibration; a
SIGKILLed runner takes its processing child with it, and the resumed session neither
loses nor duplicates a texture.

A real twin (`btfrig sim serve`) with its synthetic camera, the real pipeline, and a
calibration made from the synthetic camera's own target frames (tests/processing_sim.py).
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
from pathlib import Path

import pytest
import yaml

from btfrig.processing.calibration import load_calibration
from btfrig.session import read_journal
from tests.processing_sim import make_calibration
from tests.sessionrun import (SimServe, btfrig, check_complete_dataset, make_plan, small_scheme,
                              stopped_for_the_turntable, turntable_deg_from_the_rig, wait_until)

DOWNSCALE = 4  # the calibration's and the camera's: ChArUco needs more pixels than the kill test's 8


@pytest.fixture(scope="module")
def calibration(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_calibration(tmp_path_factory.mktemp("cal") / "cal", downscale=DOWNSCALE)


def processed_records(dataset: Path) -> list[dict]:
    path = dataset / "processing.jsonl"
    if not path.exists():
        return []
    return [r for r in read_journal(path).records if r.get("type") == "processed"]


def check_processed_once(dataset: Path, manifest: dict, cal_dir: Path) -> None:
    """Every capture processed exactly once, from the frame the session stored, with the
    calibration the manifest names; the store marks every capture done."""
    import zarr

    cal = load_calibration(cal_dir)
    # The directory is recorded relative to the dataset, so that a copied dataset still finds it.
    assert manifest["calibration"] == {"name": cal.name, "sha256": cal.sha256,
                                       "directory": os.path.relpath(cal_dir.resolve(), dataset.resolve())}
    assert manifest["processing"]["status"] == "done" and not manifest["processing"]["failed"]
    done = processed_records(dataset)
    by_capture: dict[int, list[dict]] = {}
    for r in done:
        by_capture.setdefault(r["capture"], []).append(r)
    assert sorted(by_capture) == [c["index"] for c in manifest["captures"]]
    for entry in manifest["captures"]:
        recs = by_capture[entry["index"]]
        assert len(recs) == 1, f"capture {entry['index']} processed {len(recs)} times"
        assert recs[0]["frame_sha256"] == entry["sha256"] and recs[0]["calibration_sha256"] == cal.sha256
    store = zarr.open_group(str(dataset / "textures.zarr"), mode="r")
    assert store["processed"][:].tolist() == [1] * len(manifest["captures"])
    assert store.attrs["calibration"]["sha256"] == cal.sha256
    processing = json.loads((dataset / "processing.yaml").read_text())
    assert processing["processed"] == len(manifest["captures"]) and processing["calibration"]["sha256"] == cal.sha256


def test_a_session_with_process_ends_with_every_capture_processed(rig_path: Path, calibration: Path,
                                                                  tmp_path: Path) -> None:
    scheme = small_scheme(tmp_path, rings=((30.0, 3),))
    plan_file, plan = make_plan(rig_path, f"{scheme}:{scheme}", tmp_path)
    dataset = tmp_path / "dataset"
    done = subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", "sim", "--out", dataset,
                                 "--darks", "1", "--no-progress", "--frame-timeout", "60",
                                 f"--sim-option=--camera-downscale={DOWNSCALE}", "--sim-option=--speed=50",
                                 "--process", "--calibration", calibration),
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    manifest = check_complete_dataset(dataset, plan, darks=1)
    check_processed_once(dataset, manifest, calibration)
    records = read_journal(dataset / "journal.jsonl").records
    kinds = [r["type"] for r in records]
    # The runner waited for its child before it said it stopped. (That processing runs
    # while the capture goes on is shown by the kill test below: textures are done
    # while the runner is still capturing; here, on a loaded machine, the niced child
    # may start only after the few captures are over.)
    assert kinds.count("processing_started") == 1 and kinds.index("processing_done") < kinds.index("stop")
    assert f"processing: {len(plan.captures)} captures processed, 0 already done, 0 failed" in done.stderr


def test_a_killed_session_with_process_resumes_without_losing_or_repeating_a_texture(
        rig_path: Path, calibration: Path, tmp_path: Path) -> None:
    scheme = small_scheme(tmp_path, rings=((30.0, 3),))
    plan_file, plan = make_plan(rig_path, f"{scheme}:{scheme}", tmp_path)
    camera, dataset = tmp_path / "camera", tmp_path / "dataset"
    timing = ["--frame-timeout", "60", "--no-progress"]
    rng = random.Random(20261220)
    with SimServe(rig_path, camera, args=("--speed", "50", "--camera-downscale", str(DOWNSCALE), "--control")) as sim:
        proc = subprocess.Popen(btfrig("session", "run", "--plan", plan_file, "--device", sim.port, "--frames", camera,
                                       "--out", dataset, "--darks", "1", "--process", "--calibration", calibration,
                                       *timing), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        children = []
        for kill in range(2):
            # A kill after some textures are done, while the capture goes on.
            want = len(processed_records(dataset)) + 1 + rng.randint(0, 1)
            wait_until(lambda: len(processed_records(dataset)) >= want or proc.poll() is not None, 300,
                       f"{want} processed captures")
            if proc.poll() == 3 and stopped_for_the_turntable(dataset):
                proc = subprocess.Popen(btfrig("session", "resume", dataset, *timing, "--turntable-deg",
                                               turntable_deg_from_the_rig(sim, rig_path)),
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                continue
            assert proc.poll() is None, f"the session ended before kill {kill + 1}: {proc.stderr.read()}"
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            proc.stderr.close()
            started = [r for r in read_journal(dataset / "journal.jsonl").records if r["type"] == "processing_started"]
            children.append(started[-1]["pid"])
            # The processing child died with its runner: no second writer of the store.
            wait_until(lambda: not Path(f"/proc/{children[-1]}").exists()
                       or "zombie" in Path(f"/proc/{children[-1]}/status").read_text(), 30, "the child gone")
            proc = subprocess.Popen(btfrig("session", "resume", dataset, *timing),  # --process is remembered
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        _, err = proc.communicate(timeout=900)
        if proc.returncode == 3 and stopped_for_the_turntable(dataset):
            proc = subprocess.Popen(btfrig("session", "resume", dataset, *timing, "--turntable-deg",
                                           turntable_deg_from_the_rig(sim, rig_path)),
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            _, err = proc.communicate(timeout=900)
        assert proc.returncode == 0, err
    manifest = check_complete_dataset(dataset, plan, darks=1)
    check_processed_once(dataset, manifest, calibration)
    assert len([r for r in read_journal(dataset / "journal.jsonl").records if r["type"] == "processing_started"]) >= 3
    assert os.path.exists(dataset / "textures.zarr")
    assert yaml.safe_load((dataset / "dataset.yaml").read_text())["calibration"]["sha256"]


def test_a_processing_failure_is_recorded_and_the_capture_goes_on(rig_path: Path, tmp_path: Path) -> None:
    scheme = small_scheme(tmp_path, rings=((30.0, 2),))
    plan_file, plan = make_plan(rig_path, f"{scheme}:{scheme}", tmp_path)
    broken = tmp_path / "broken-cal"
    broken.mkdir()
    (broken / "calibration.yaml").write_text("parts: [not, a, calibration\n")  # a torn index
    dataset = tmp_path / "dataset"
    done = subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", "sim", "--out", dataset,
                                 "--darks", "1", "--no-progress", "--frame-timeout", "60",
                                 "--sim-option=--camera-downscale=8", "--sim-option=--speed=50",
                                 "--process", "--calibration", broken),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    manifest = check_complete_dataset(dataset, plan, darks=1)
    failed = [r for r in read_journal(dataset / "journal.jsonl").records if r["type"] == "processing_failed"]
    assert len(failed) == 1 and "geometry.json: missing" in failed[0]["message"], failed
    assert manifest["processing"]["status"] == "failed" and manifest["calibration"] is None
    assert "processing stopped (the capture goes on" in done.stderr
    assert not (dataset / "textures.zarr").exists()
