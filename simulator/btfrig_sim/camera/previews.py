"""Render the preview figures of docs/camera-simulator.md.

    python -m btfrig_sim.camera.previews docs/figures

Each figure goes through the whole chain: render, sensor, DNG, rawpy (AHD demosaic,
camera white balance, sRGB), except the ground-truth panel, which is `Corduroy.btf`.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np
import rawpy

from btfrig.atomic_file import write_atomic
from btfrig.rig import load_rig

from .camera import SyntheticCamera, TargetPose
from .colour import srgb_encode

PREVIEW_WIDTH = 560


def _developed(path: Path) -> np.ndarray:
    with rawpy.imread(str(path)) as r:
        rgb = r.postprocess(use_camera_wb=True, output_bps=8, user_flip=0, no_auto_bright=True, bright=1.6)
    h, w = rgb.shape[:2]
    small = cv2.resize(rgb, (PREVIEW_WIDTH, round(h * PREVIEW_WIDTH / w)), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(small, cv2.COLOR_RGB2BGR)


def _save(path: Path, bgr: np.ndarray) -> None:
    ok, buf = cv2.imencode(".png", bgr)
    if not ok:
        raise RuntimeError(f"could not encode {path}")
    write_atomic(path, buf.tobytes())


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    (w, h), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, 0.5, 1)
    cv2.rectangle(out, (4, 6), (12 + w, 12 + h + 6), (0, 0, 0), -1)
    cv2.putText(out, text, (8, 12 + h), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def render_previews(out_dir: Path) -> list[Path]:
    out_dir.mkdir(parents=True, exist_ok=True)
    rig = load_rig()
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        cam = SyntheticCamera(rig, tmp, seed=0)
        poses = [
            ({"S1": 0.0, "S2": 0.0, "S3": 0.0, "S4": 40.0}, "S1 0, S2 0, S3 0, light 40 deg"),
            ({"S1": 25.0, "S2": -15.0, "S3": 40.0, "S4": 45.0}, "S1 25, S2 -15, S3 40, light 45 deg"),
            ({"S1": -55.0, "S2": 20.0, "S3": 100.0, "S4": 80.0}, "S1 -55, S2 20, S3 100, light 80 deg"),
            ({"S1": 0.0, "S2": 60.0, "S3": 0.0, "S4": 140.0}, "S1 0, S2 60, S3 0, light 140 deg (grazing)"),
        ]
        tiles = [_label(_developed(cam.capture(j, True, float(k))), text) for k, (j, text) in enumerate(poses)]
        grid = np.vstack([np.hstack(tiles[:2]), np.hstack(tiles[2:])])
        written.append(out_dir / "camera-sample-poses.png")
        _save(written[-1], grid)

        charuco = _developed(cam.capture_target("charuco", pose=TargetPose.tilted(20, -25, 10), light_alpha_deg=20, sim_time_s=10))
        checker = _developed(
            cam.capture_target("colorchecker", pose=TargetPose.tilted(offset_m=(0, 0, -0.3)), light_alpha_deg=25, exposure_s=0.8, sim_time_s=11)
        )
        written.append(out_dir / "camera-targets.png")
        _save(written[-1], np.hstack([_label(charuco, "ChArUco 9x6, tilted"), _label(checker, "ColorChecker 24 at 1.3 m")]))

        cam.temperature_c = 45.0
        dark = cam.capture_dark(sim_time_s=12, exposure_s=30.0)
        with rawpy.imread(str(dark)) as r:
            raw = r.raw_image_visible.astype(np.float32) - cam.sensor.params.black_level
        # 4×4 max-pooling keeps every hot photosite visible at preview size.
        h, w = raw.shape
        pooled = raw[: h - h % 4, : w - w % 4].reshape(h // 4, 4, w // 4, 4).max(axis=(1, 3))
        stretched = np.clip(pooled / 200.0 * 255, 0, 255).astype(np.uint8)
        written.append(out_dir / "camera-dark-frame.png")
        _save(written[-1], _label(cv2.cvtColor(stretched, cv2.COLOR_GRAY2BGR), "dark frame, 30 s at 45 C, 0-200 DN (4x4 max)"))

        panels = []
        for (ti, pi, to, po), text in (
            ((30, 0, 0, 0), "ti 30 pi 0 / to 0"),
            ((75, 0, 0, 0), "ti 75 pi 0 (across wales)"),
            ((75, 90, 0, 0), "ti 75 pi 90 (along wales)"),
            ((45, 90, 45, 270), "ti 45 pi 90 / to 45 po 270"),
            ((45, 0, 45, 180), "ti 45 pi 0 / to 45 po 180"),
            ((60, 30, 75, 200), "ti 60 pi 30 / to 75 po 200"),
        ):
            tex = cam.fabric.btf(ti, pi, to, po, texel_mm=0.25)[:120, :120]  # a 30 mm corner
            srgb = srgb_encode(tex / 0.12)
            img = (cv2.resize(srgb, (240, 240), interpolation=cv2.INTER_NEAREST) * 255).astype(np.uint8)
            panels.append(_label(cv2.cvtColor(img, cv2.COLOR_RGB2BGR), text).copy())
        for p in panels:
            cv2.rectangle(p, (0, 0), (239, 239), (80, 80, 80), 1)
        written.append(out_dir / "camera-btf-ground-truth.png")
        _save(written[-1], np.vstack([np.hstack(panels[:3]), np.hstack(panels[3:])]))
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out_dir", type=Path, nargs="?", default=Path("docs/figures"))
    args = parser.parse_args(argv)
    for p in render_previews(args.out_dir):
        print(p)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
