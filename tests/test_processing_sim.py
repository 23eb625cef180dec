"""Calibration and processing on the synthetic camera, checked against its ground truth.

One calibration (ChArUco views, the holder at home, white cards, a ColorChecker, lens-cap
darks) and one small filipA × filipA dataset are shot at the camera's default size
(1504 × 1004) and shared by the tests of this module. The figures asserted here are
the ones docs/processing.md states.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from btfrig.cli import main
from btfrig.planning.kinematics import angles
from btfrig.processing.accuracy import registration_error_texels, texture_psnr
from btfrig.processing.calibration import load_calibration
from btfrig.processing.pipeline import PROCESSING_JOURNAL, PROCESSING_MANIFEST, process_dataset
from btfrig.processing.store import STORE_NAME

from .processing_sim import camera, make_calibration, make_dataset, make_plan, processed_records

# A spread of the plan, named by the scheme's requested (θi, φi, θo, φo) so that a change of
# the plan's capture order does not silently swap the views: frontal, 45° (markers to
# start from), 60° and 75° with the sample's edges along the pixel rows (the pose to start
# from), and a grazing 75° pair at an azimuth.
VIEWS = ((0, 0, 0, 0), (0, 0, 45, 0), (0, 0, 60, 0), (0, 0, 75, 0), (75, 240, 75, 120))
MAX_RMS_TEXELS = 0.25  # the target, for every view (docs/processing.md)


def min_psnr_db(view: tuple) -> float:
    """The PSNR floor of each view: 1 dB under what it measured (docs/processing.md, 2026-12-20).

    The figure falls with obliquity and towards the specular direction: the camera's
    pixel spans more of the sample across the view than the 0.1 mm texel, and the Bayer
    mosaic samples red and blue at half the rate (colour moiré on the wales), so the
    floor is the camera's resolution, not registration.
    """
    return {(0, 0, 0, 0): 32.5, (0, 0, 45, 0): 23.6, (0, 0, 60, 0): 22.2, (0, 0, 75, 0): 18.7,
            (75, 240, 75, 120): 15.1}[view]


def _capture_indices(plan_file) -> list[int]:
    from btfrig.planning.plan_file import load_plan

    plan = load_plan(plan_file)
    index = {tuple(int(round(v)) for v in c.requested.as_tuple()): c.index for c in plan.captures}
    return sorted(index[v] for v in VIEWS)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    root = tmp_path_factory.mktemp("processing")
    cal = make_calibration(root / "cal", downscale=4)
    plan = make_plan(root)
    captures = _capture_indices(plan)
    ds = make_dataset(root / "ds", plan, captures=captures, downscale=4)
    summary = process_dataset(ds.root, cal, workers=2)
    return {"root": root, "cal": cal, "plan": plan, "ds": ds, "summary": summary, "captures": captures}


def test_calibration_quality_figures(work):
    cal = load_calibration(work["cal"])
    truth = camera(work["root"] / "truth", downscale=4)
    g = cal.geometry
    assert g.rms_px < 0.1
    np.testing.assert_allclose(np.diag(g.camera_matrix)[:2], np.diag(truth.camera_matrix)[:2], rtol=0.005)
    # The principal point is as far from the truth as the fit's own spread says it may be
    # (about 1.9 px at 8 views with a 105 mm lens; docs/processing.md, "Geometry"), and
    # that spread is reported with the calibration.
    sd = np.asarray(g.principal_point_sd_px)
    off = np.abs(g.camera_matrix[:2, 2] - truth.camera_matrix[:2, 2])
    assert np.all((sd > 0.3) & (sd < 3.0)) and np.all(off < 3 * sd), (off, sd)
    assert np.mean(cal.colour.delta_e) < 1.0 and np.max(cal.colour.delta_e) < 3.0
    # Light: 60 000 e-/s from a white card facing the lamp, 0.30 DN/e- (green).
    assert cal.light_intensity[1] == pytest.approx(60000 * 0.30, rel=0.02)
    index = (work["cal"] / "calibration.yaml").read_text()
    assert "rms_px" in index and "principal_point_sd_px" in index and "delta_e2000_mean" in index
    assert cal.sha256 in index


def test_textures_match_the_ground_truth(work):
    import zarr

    from btfrig_sim.camera import read_capture_info

    summary, ds = work["summary"], work["ds"]
    assert sorted(summary.processed) == work["captures"] and not summary.failed
    cal = load_calibration(work["cal"])
    truth = camera(work["root"] / "truth2", downscale=4)
    store = zarr.open_group(str(ds.root / STORE_NAME), mode="r")
    processed = json.loads((ds.root / PROCESSING_MANIFEST).read_text())
    g = np.linspace(-48, 48, 9)
    xx, yy = np.meshgrid(g, g)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    from btfrig.planning.plan_file import load_plan

    plan = load_plan(work["plan"])
    methods = {}
    for c in work["captures"]:
        view = tuple(int(round(v)) for v in plan.captures[c].requested.as_tuple())
        frame = ds.root / f"raw/capture-{c:05d}.dng"
        sim = read_capture_info(frame)["simulation"]
        record = processed["captures"][str(c)]
        h = np.array(processed_records(ds.root)[c]["info"]["homography"])
        true_px = truth.project_sample_points(sim["joint_deg"], np.column_stack([pts, np.zeros(len(pts))]))
        err = registration_error_texels(true_px, pts, h, cal.geometry)
        rms = float(np.sqrt(np.mean(err**2)))
        methods[view] = record["registration"]
        assert rms < MAX_RMS_TEXELS, (view, record["registration"], rms)
        ti, pi = angles(np.array(sim["wi_sample"]))
        to, po = angles(np.array(sim["wo_sample"]))
        gt = truth.fabric.btf(ti, pi, to, po, texel_mm=100 / 1024)
        tex = np.asarray(store["textures"][c], np.float32)
        psnr = texture_psnr(tex, gt)
        assert psnr > min_psnr_db(view), (view, psnr)
    # Every view was refined by the holder fit; where the markers are too oblique the fit started from the pose.
    assert set(methods.values()) == {"markers+fit", "pose+fit"}, methods
    assert methods[(0, 0, 0, 0)] == "markers+fit" and methods[(0, 0, 75, 0)] == "pose+fit"
    assert store.attrs["calibration"]["sha256"] == cal.sha256



def test_rerun_is_idempotent_and_resumes_after_a_crash(work):
    ds = work["ds"]
    chunks = {c: r["chunks_sha256"] for c, r in processed_records(ds.root).items()}
    again = process_dataset(ds.root, workers=1)  # the calibration recorded last time
    assert again.processed == [] and sorted(again.skipped) == work["captures"]
    # A crash after the chunk of the last capture but before its journal line was complete:
    lines = (ds.root / PROCESSING_JOURNAL).read_bytes().split(b"\n")
    last_processed = max(i for i, line in enumerate(lines) if b'"processed"' in line)
    victim = json.loads(lines[last_processed])["capture"]
    torn = b"\n".join(lines[:last_processed]) + b"\n" + lines[last_processed][:40]
    (ds.root / PROCESSING_JOURNAL).write_bytes(torn)
    resumed = process_dataset(ds.root, workers=1)
    assert resumed.processed == [victim]
    assert processed_records(ds.root)[victim]["chunks_sha256"] == chunks[victim]  # same bytes as before
    manifest = json.loads((ds.root / PROCESSING_MANIFEST).read_text())
    raw = f"raw/capture-{victim:05d}.dng"
    assert manifest["files"][raw] == json.loads(
        next(line for line in (ds.root / "journal.jsonl").read_text().splitlines() if raw in line))["sha256"]
    assert any(k.startswith(f"{STORE_NAME}/textures/c/{victim}/") for k in manifest["files"])


REPO = Path(__file__).resolve().parents[1]
BTF_EXTRACTOR = REPO / "build" / "btf-extractor-venv" / "bin" / "python"
READ_BACK = """
import json, sys
import numpy as np
from btf_extractor import Ubo2003
btf = Ubo2003(sys.argv[1])
out = {}
for a in sorted(btf.angles_set):
    img = btf.angles_to_image(*a)
    out[" ".join(map(str, a))] = [list(img.shape), img[..., ::-1].astype(float).mean(axis=(0, 1)).tolist()]
print(json.dumps(out))
"""


def test_btf_extractor_reads_our_ubo2003_export(work, tmp_path):
    import zarr

    from btfrig.planning.plan_file import load_plan
    from btfrig.processing.exports import srgb8

    assert BTF_EXTRACTOR.exists(), "make btf-extractor (scripts/install-btf-extractor.sh) builds its venv"
    out = tmp_path / "corduroy.zip"
    assert main(["export", str(work["ds"].root), "--format", "ubo2003", "-o", str(out), "--quiet"]) == 0
    got = json.loads(subprocess.run([str(BTF_EXTRACTOR), "-c", READ_BACK, str(out)], check=True,
                                    capture_output=True, text=True).stdout)
    plan = load_plan(work["ds"].root / "plan.yaml")
    store = zarr.open_group(str(work["ds"].root / STORE_NAME), mode="r")
    want = {}
    for c in work["captures"]:
        a = " ".join(str(int(round(v))) for v in plan.captures[c].requested.as_tuple())
        want[a] = srgb8(np.asarray(store["tiles"][c], np.float32)).astype(float).mean(axis=(0, 1))
    assert set(got) == set(want)
    for a, (shape, mean) in got.items():
        assert shape == [256, 256, 3]
        np.testing.assert_allclose(mean, want[a], atol=1.5)  # JPEG at quality 95


def test_npz_and_tiff_exports(work, tmp_path):
    import tifffile
    import zarr

    ds = work["ds"].root
    assert main(["export", str(ds), "--format", "npz", "-o", str(tmp_path / "c.btf.npz"), "--quiet"]) == 0
    assert main(["export", str(ds), "--format", "tiff", "-o", str(tmp_path / "tif"), "--quiet"]) == 0
    store = zarr.open_group(str(ds / STORE_NAME), mode="r")
    with np.load(tmp_path / "c.btf.npz") as z:
        assert z["images"].shape == (len(work["captures"]), 256, 256, 3) and z["angles"].shape == (len(work["captures"]), 4)
        np.testing.assert_array_equal(z["captures"], work["captures"])
        np.testing.assert_allclose(z["angles"], np.asarray(store["angles_deg"][:])[work["captures"]])
    tif = tifffile.imread(tmp_path / "tif" / f"capture-{work['captures'][1]:05d}.tif")
    assert tif.dtype == np.uint16 and tif.shape == (1024, 1024, 3)
    tex = np.asarray(store["textures"][work["captures"][1]], np.float32)
    # A 16-bit TIFF holds no negative values: noise below the dark level is clipped to 0.
    np.testing.assert_allclose(tif / 65535 * 2.0 / np.pi, np.clip(tex, 0, None), atol=2e-4 + 2e-3 * tex.max())


def test_dask_cluster_gives_the_same_textures_as_the_local_pool(work, tmp_path):
    from distributed import LocalCluster

    copy = tmp_path / "ds"
    shutil.copytree(work["ds"].root, copy, ignore=shutil.ignore_patterns(STORE_NAME, PROCESSING_JOURNAL, PROCESSING_MANIFEST))
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        summary = process_dataset(copy, work["cal"], scheduler=cluster.scheduler_address)
    assert sorted(summary.processed) == work["captures"]
    local = {c: r["chunks_sha256"] for c, r in processed_records(work["ds"].root).items()}
    remote = {c: r["chunks_sha256"] for c, r in processed_records(copy).items()}
    assert remote == local


def test_a_frame_that_is_not_a_raw_is_recorded_and_the_rest_processed(work, tmp_path):
    copy = tmp_path / "ds"
    shutil.copytree(work["ds"].root, copy, ignore=shutil.ignore_patterns(STORE_NAME, PROCESSING_JOURNAL, PROCESSING_MANIFEST))
    bad = copy / f"raw/capture-{work['captures'][0]:05d}.dng"
    bad.write_bytes(b"not a raw" * 1000)
    code = main(["process", str(copy), "--calibration", str(work["cal"]), "--workers", "1", "--json"])
    assert code == 1
    manifest = json.loads((copy / PROCESSING_MANIFEST).read_text())
    assert "not a camera RAW" in manifest["failed"][str(work["captures"][0])]
    assert sorted(int(c) for c in manifest["captures"]) == work["captures"][1:]
    assert bad.read_bytes() == b"not a raw" * 1000  # the original is left as it was


def test_processing_follows_a_session_that_is_still_capturing(work, tmp_path):
    import threading

    from btfrig.session.events import make_event

    from .processing_sim import shoot

    ds = make_dataset(tmp_path / "live", work["plan"], captures=[0], downscale=4, stop=False)
    rig, plan = ds.load()
    result = {}
    worker = threading.Thread(target=lambda: result.update(s=process_dataset(ds.root, work["cal"], workers=1,
                                                                              follow=True, poll_s=0.2)))
    worker.start()
    cam = camera(ds.incoming, downscale=4, seed=12)
    with ds.open_journal() as journal:
        shoot(ds, journal, cam, plan.captures[1], 30.0)  # stored while processing runs
        assert worker.is_alive()  # the session has not stopped: processing waits for more
        journal.append(make_event("stop", exit_status="complete"))
    worker.join(timeout=600)
    assert not worker.is_alive()
    assert sorted(result["s"].processed) == [0, 1]
