"""The simulator's technician: shoots the calibration frames with the synthetic camera.

    python scripts/sim_calibration.py FRAMES [--downscale 4] [--seed 0]

writes FRAMES/charuco/ (10 board poses), FRAMES/home/ (the holder, every joint at 0),
FRAMES/white/ (two white cards at the sample, lit from the arm's smallest angle),
FRAMES/colorchecker/ (the chart, lit the same) and FRAMES/dark/ (two lens-cap frames),
the roles `btfrig calibrate PART --frames FRAMES` reads (docs/processing.md). On the
real rig the technician places each target and the session shoots it.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def shoot(out: Path, *, downscale: int = 4, seed: int = 0, rig_file: Path | None = None, charuco_views: int = 10) -> Path:
    from btfrig.rig import load_rig
    from btfrig_sim.camera import SyntheticCamera, charuco_calibration_poses

    rig = load_rig(rig_file) if rig_file else load_rig()
    alpha = rig.min_light_angle_deg
    t = 0.0
    for role, shots in (
        ("charuco", [("charuco", {"pose": p}) for p in charuco_calibration_poses(charuco_views, seed=1)]),
        ("home", [("sample", {})]),
        ("white", [("white", {"light_alpha_deg": alpha})] * 2),
        ("colorchecker", [("colorchecker", {"light_alpha_deg": alpha})]),
        ("dark", [("dark", {})] * 2),
    ):
        folder = out / role
        if folder.exists():
            shutil.rmtree(folder)
        cam = SyntheticCamera(rig, folder, seed=seed, downscale=downscale)
        for kind, kw in shots:
            if kind == "sample":
                cam.capture({j: 0.0 for j in rig.joints}, True, t)
            else:
                cam.capture_target(kind, sim_time_s=t, **kw)
            t += 1.0
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("frames", type=Path)
    parser.add_argument("--downscale", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--rig", type=Path, default=None)
    args = parser.parse_args(argv)
    shoot(args.frames, downscale=args.downscale, seed=args.seed, rig_file=args.rig)
    print(f"calibration frames in {args.frames}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
