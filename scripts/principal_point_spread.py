#!/usr/bin/env python3
"""How well ChArUco views determine the principal point (docs/processing.md, "Geometry").

    PYTHONPATH=. .venv/bin/python scripts/principal_point_spread.py WORKDIR [VIEWS]

Renders VIEWS (default 32) board poses with the synthetic camera at 1504 × 1004, detects
the corners once, then calibrates on the first 8, 16 and all views, with the tangential
distortion fitted (as `calibrate_geometry` does) and fixed at zero, and prints one JSON
line per fit: the principal point's offset from the truth and the fit's own σ.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np

from btfrig.processing.calibrate import _grey8
from btfrig.processing.geometry import CharucoBoardSpec, detect_charuco
from btfrig_sim.camera import charuco_calibration_poses
from tests.processing_sim import camera


def main(argv: list[str]) -> int:
    work = Path(argv[1])
    n = int(argv[2]) if len(argv) > 2 else 32
    truth = camera(work / "truth", downscale=4).camera_matrix
    cam = camera(work / "frames", downscale=4, seed=5)
    board = CharucoBoardSpec().board()
    obj, img, size = [], [], None
    for k, pose in enumerate(charuco_calibration_poses(n, seed=1)):
        grey, size = _grey8(cam.capture_target("charuco", pose=pose, sim_time_s=float(k)))
        corners, ids = detect_charuco(grey)
        o, i = board.matchImagePoints(corners.reshape(-1, 1, 2), ids.reshape(-1, 1))
        obj.append(np.asarray(o, np.float32).reshape(-1, 3))
        img.append(np.asarray(i, np.float32).reshape(-1, 2))
    for tangential, flags in (("fitted", cv2.CALIB_FIX_K3), ("zero", cv2.CALIB_FIX_K3 | cv2.CALIB_ZERO_TANGENT_DIST)):
        for m in sorted({8, 16, len(obj)}):
            rms, k, _, _, _, sd, _, _ = cv2.calibrateCameraExtended(obj[:m], img[:m], size, None, None, flags=flags)
            sd = np.asarray(sd).ravel()
            print(json.dumps({"views": m, "tangential": tangential, "rms_px": round(float(rms), 4),
                              "offset_px": [round(float(k[0, 2] - truth[0, 2]), 2), round(float(k[1, 2] - truth[1, 2]), 2)],
                              "sd_px": [round(float(sd[2]), 2), round(float(sd[3]), 2)]}), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
