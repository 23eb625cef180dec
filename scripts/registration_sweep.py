"""Registration error and texture PSNR of every view of a plan, on the synthetic camera.

    python scripts/registration_sweep.py WORKDIR [CAPTURE ...] [--json OUT]

Shoots (once; cached in WORKDIR) a calibration and every capture of filipA × filipA at
1504 × 1004 with the synthetic camera, then processes each frame with `process_frame`
and prints one JSON line per capture: the view, the registration method, the error in
texels RMS (81 points over the sample, projected by the true camera) and the PSNR
against the fabric's exact BTF (`psnr`; `psnr_camera_dirs` uses, per texel, the
direction to the camera's centre instead of one direction for all). The figures in
docs/processing.md ("Accuracy of the textures") come from this. Give capture indices to
do only those. Run it niced: rendering the 121 frames takes several CPU minutes.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from btfrig.atomic_file import write_atomic  # noqa: E402
from btfrig.planning.kinematics import angles, sample_rotation  # noqa: E402
from btfrig.planning.plan_file import load_plan  # noqa: E402
from btfrig.processing.accuracy import registration_error_texels, texture_psnr  # noqa: E402
from btfrig.processing.calibration import load_calibration  # noqa: E402
from btfrig.processing.dark import master_dark  # noqa: E402
from btfrig.processing.frame import process_frame  # noqa: E402
from btfrig.processing.raw import read_mosaic  # noqa: E402
from btfrig.processing.registration import HolderMarkers  # noqa: E402
from btfrig.rig import load_rig  # noqa: E402
from btfrig_sim.camera import read_capture_info  # noqa: E402
from tests.processing_sim import RIG_FILE, camera, make_calibration, make_plan  # noqa: E402


def main(argv: list[str]) -> int:
    out_json = argv[argv.index("--json") + 1] if "--json" in argv else None
    args = [a for a in argv[1:] if not a.startswith("--") and a != out_json]
    work = Path(args[0])
    work.mkdir(parents=True, exist_ok=True)
    rig = load_rig(RIG_FILE)
    if not (work / "cal" / "calibration.yaml").exists():
        make_calibration(work / "cal", downscale=4)
    cal = load_calibration(work / "cal")
    plan = load_plan(make_plan(work))
    captures = [int(a) for a in args[1:]] or [c.index for c in plan.captures]
    frames = work / "frames"
    frames.mkdir(exist_ok=True)
    cam = camera(work / "camera", downscale=4, seed=11)
    for k in range(2):
        if not (work / f"dark{k}.dng").exists():
            cam.capture_dark(float(k)).rename(work / f"dark{k}.dng")
    dark = master_dark([read_mosaic(work / f"dark{k}.dng").data for k in range(2)], exposure_s=rig.camera.exposure_s)
    truth = camera(work / "truth", downscale=4)
    markers = HolderMarkers.from_rig(rig)
    g = np.linspace(-48, 48, 9)
    pts = np.column_stack([a.ravel() for a in np.meshgrid(g, g)])
    n = 1024
    tx = (np.arange(n) + 0.5) * 100 / n - 50
    xx, yy = np.meshgrid(tx, -tx)
    rows = []
    for c in captures:
        cap = plan.captures[c]
        f = frames / f"capture-{c:05d}.dng"
        if not f.exists():
            cam.capture(dict(cap.joint_deg), True, 10.0 + 2 * c).rename(f)
        sim = read_capture_info(f)["simulation"]
        t = time.process_time()
        r = process_frame(f, cal, markers=markers, sample_rotation_world=sample_rotation(rig, cap.joint_deg),
                          exposure_s=rig.camera.exposure_s, dark=dark)
        cpu = time.process_time() - t
        true_px = truth.project_sample_points(sim["joint_deg"], np.column_stack([pts, np.zeros(len(pts))]))
        err = registration_error_texels(true_px, pts, r.homography, cal.geometry)
        ti, pi = angles(np.array(sim["wi_sample"]))
        to, po = angles(np.array(sim["wo_sample"]))
        psnr = texture_psnr(r.normtexture, truth.fabric.btf(ti, pi, to, po, texel_mm=100 / n))
        centre = sample_rotation(rig, sim["joint_deg"]).T @ truth.pose.centre * 1000.0
        wo = np.column_stack([centre[0] - xx.ravel(), centre[1] - yy.ravel(), np.full(xx.size, centre[2])])
        wo /= np.linalg.norm(wo, axis=1, keepdims=True)
        seen = truth.fabric.btf_points(xx.ravel(), yy.ravel(), np.array(sim["wi_sample"]), wo).reshape(n, n, 3)
        row = {"capture": c, "requested": [round(v) for v in cap.requested.as_tuple()], "theta_o": round(to, 1),
               "method": r.info["registration"], "rms_texels": round(float(np.sqrt(np.mean(err ** 2))), 3),
               "max_texels": round(float(err.max()), 3), "psnr": round(psnr, 2),
               "psnr_camera_dirs": round(texture_psnr(r.normtexture, seen), 2), "cpu_s": round(cpu, 2),
               "holder_fit": r.info.get("holder_fit")}
        rows.append(row)
        print(json.dumps(row), flush=True)
    if out_json:
        write_atomic(Path(out_json), json.dumps(rows, indent=1).encode())
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
