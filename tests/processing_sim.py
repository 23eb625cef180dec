"""Synthetic-camera material for the processing tests: a calibration and small datasets.

The datasets are made with the session package's own Dataset and Journal (the files a
real session writes): frames rendered by the synthetic camera at the plan's poses are
stored under raw/ and darks/ and journalled as `frame_stored`, as the run engine does.
"""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

from btfrig.rig import load_rig
from btfrig.session.dataset import Dataset
from btfrig.session.events import make_event

from btfrig.processing import calibrate as C
from btfrig.processing.calibration import master_dark_bytes, write_part
from btfrig.processing.pipeline import PROCESSING_JOURNAL

REPO = Path(__file__).resolve().parents[1]
RIG_FILE = REPO / "calibration" / "rigs" / "azari2017.yaml"


def camera(out: Path, *, downscale: int, seed: int = 0, **kw):
    from btfrig_sim.camera import SyntheticCamera

    return SyntheticCamera(load_rig(RIG_FILE), out, seed=seed, downscale=downscale, **kw)


def make_calibration(out: Path, *, downscale: int, charuco_views: int = 8, seed: int = 5) -> Path:
    from btfrig_sim.camera import charuco_calibration_poses

    rig = load_rig(RIG_FILE)
    cam = camera(out / "frames", downscale=downscale, seed=seed)
    charuco = [cam.capture_target("charuco", pose=p, sim_time_s=float(k))
               for k, p in enumerate(charuco_calibration_poses(charuco_views, seed=1))]
    home = cam.capture({j: 0.0 for j in rig.joints}, True, 20.0)
    write_part(out, "geometry", C.geometry_from_frames(charuco, home, rig).to_dict())
    alpha = rig.min_light_angle_deg
    whites = [cam.capture_target("white", light_alpha_deg=alpha, sim_time_s=30.0 + k) for k in range(2)]
    flat = C.flat_from_frames(whites, rig, light_alpha_deg=alpha, albedo=0.9)
    write_part(out, "flat", flat)
    checker = cam.capture_target("colorchecker", light_alpha_deg=alpha, sim_time_s=40.0)
    write_part(out, "colour", C.colour_from_frames(checker, flat))
    darks = [cam.capture_dark(50.0 + k) for k in range(2)]
    write_part(out, "dark", master_dark_bytes(C.dark_from_frames(darks)))
    return out


def make_plan(out: Path, scheme: str = "filipA:filipA") -> Path:
    plan = out / "plan.yaml"
    if not plan.exists():
        subprocess.run([sys.executable, "-m", "btfrig.cli", "plan", "--scheme", scheme, "--rig", str(RIG_FILE),
                        "--out", str(plan)], check=True, stdout=subprocess.DEVNULL)
    return plan


def make_dataset(root: Path, plan_file: Path, *, captures: list[int] | None, downscale: int, darks: int = 2,
                 seed: int = 11, stop: bool = True, **camera_kw) -> Dataset:
    """A dataset with `captures` (plan indices; None: all) shot by the synthetic camera."""
    ds = Dataset.create(root, plan_file=plan_file, rig_file=RIG_FILE)
    rig, plan = ds.load()
    cam = camera(ds.incoming, downscale=downscale, seed=seed, **camera_kw)
    with ds.open_journal() as journal:
        journal.append(make_event("start", dataset_id="test", darks=darks, device={"kind": "synthetic"}))
        t = 0.0
        for k in range(darks):
            store(ds, journal, cam.capture_dark(t), f"dark:start:{k}", None, f"darks/start-{k}")
            t += 1.0
        chosen = plan.captures if captures is None else [plan.captures[i] for i in captures]
        for c in chosen:
            shoot(ds, journal, cam, c, t)
            t += 2.0
        if stop:
            journal.append(make_event("stop", exit_status="complete"))
    return ds


def shoot(ds: Dataset, journal, cam, capture, t: float) -> Path:
    path = cam.capture(dict(capture.joint_deg), True, t)
    return store(ds, journal, path, f"capture:{capture.index}", capture.index, f"raw/capture-{capture.index:05d}")


def store(ds: Dataset, journal, path: Path, shot: str, capture: int | None, store_as: str) -> Path:
    sha = hashlib.sha256(path.read_bytes()).hexdigest()
    dest = ds.store(path, store_as)
    journal.append(make_event("frame_stored", capture=capture, shot=shot, file=str(dest.relative_to(ds.root)), sha256=sha))
    return dest


def processed_records(root: Path) -> dict[int, dict]:
    """The last `processed` record of each capture in a dataset's processing journal."""
    out = {}
    for line in (root / PROCESSING_JOURNAL).read_text().splitlines():
        r = json.loads(line)
        if r.get("type") == "processed":
            out[r["capture"]] = r
    return out
