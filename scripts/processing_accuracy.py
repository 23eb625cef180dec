"""Accuracy of a processed simulator dataset against the synthetic camera's ground truth.

    python scripts/processing_accuracy.py DATASET [--json OUT]

For every processed capture: the registration error (texels RMS at the store's size,
81 points over the sample projected by the true camera at the pose the DNG records)
and the texture PSNR against the fabric's exact BTF for the DNG's true directions;
with the calibration's ΔE2000. Prints a summary by view elevation.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np


def evaluate(dataset: Path) -> dict:
    import zarr

    from btfrig.planning.kinematics import angles
    from btfrig.processing.accuracy import registration_error_texels, texture_psnr
    from btfrig.processing.calibration import load_calibration
    from btfrig.rig import load_rig
    from btfrig_sim.camera import SyntheticCamera, read_capture_info

    store = zarr.open_group(str(dataset / "textures.zarr"), mode="r")
    # Recorded relative to the dataset (absolute in older stores, which `/` keeps as it is).
    cal = load_calibration(dataset / store.attrs["calibration"]["directory"])
    size = int(store.attrs["size"])
    records = {}
    for line in (dataset / "processing.jsonl").read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        if r.get("type") == "processed" and r.get("calibration_sha256") == cal.sha256:
            records[r["capture"]] = r
    frames = {}
    for line in (dataset / "journal.jsonl").read_text().splitlines():
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        if r.get("type") == "frame_stored" and r.get("capture") is not None:
            frames[r["capture"]] = dataset / r["file"]
    rig = load_rig(dataset / "rig.yaml")
    import tempfile

    truth = SyntheticCamera(rig, tempfile.mkdtemp(prefix="btfrig-truth-"), seed=0, downscale=6016 // cal.geometry.width)
    g = np.linspace(-48, 48, 9)
    xx, yy = np.meshgrid(g, g)
    pts = np.column_stack([xx.ravel(), yy.ravel()])
    rows = []
    for c, rec in sorted(records.items()):
        sim = read_capture_info(frames[c])["simulation"]
        px = truth.project_sample_points(sim["joint_deg"], np.column_stack([pts, np.zeros(len(pts))]))
        err = registration_error_texels(px, pts, np.array(rec["info"]["homography"]), cal.geometry, size=size)
        ti, pi = angles(np.array(sim["wi_sample"]))
        to, po = angles(np.array(sim["wo_sample"]))
        gt = truth.fabric.btf(ti, pi, to, po, texel_mm=rig.sample.size_mm[0] / size)
        psnr = texture_psnr(np.asarray(store["textures"][c], np.float32), gt)
        rows.append({"capture": c, "theta_o": round(to, 1), "registration": rec["info"]["registration"],
                     "rms_texels": round(float(np.sqrt(np.mean(err**2))), 4), "psnr_db": round(psnr, 2)})
    by_view = {}
    for r in rows:
        key = f"{int(round(r['theta_o'] / 15) * 15)}"
        by_view.setdefault(key, []).append(r)
    summary = {
        k: {"captures": len(v), "registration": sorted({r["registration"] for r in v}),
            "rms_texels_max": max(r["rms_texels"] for r in v), "psnr_db_min": min(r["psnr_db"] for r in v),
            "psnr_db_mean": round(float(np.mean([r["psnr_db"] for r in v])), 2)}
        for k, v in sorted(by_view.items(), key=lambda kv: int(kv[0]))
    }
    # Methods: markers | pose, refined by the holder fit as markers+fit | pose+fit.
    markers = [r["rms_texels"] for r in rows if r["registration"].startswith("markers")]
    return {"captures": len(rows), "by_theta_o": summary,
            "rms_texels_max": max((r["rms_texels"] for r in rows), default=None),
            "markers_rms_texels_max": max(markers) if markers else None,
            "delta_e2000_mean": round(float(np.mean(cal.colour.delta_e)), 3),
            "delta_e2000_max": round(float(np.max(cal.colour.delta_e)), 3), "per_capture": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args(argv)
    result = evaluate(args.dataset)
    if args.json:
        from btfrig.atomic_file import write_atomic

        write_atomic(args.json, (json.dumps(result, indent=1) + "\n").encode())
    print(json.dumps({k: v for k, v in result.items() if k != "per_capture"}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
