"""Synthetic camera benchmark: render time per frame, against decoding the same frame.

Figures, all from one run (written to the "camera" section of docs/benchmarks.md):

- construction (rays, undistortion, textures, horizon map; once per session);
- one capture at the default 1504 × 1004 (downscale 4), split into rendering (rays to
  radiance, fabric ray march, colour, blur), sensor (mosaic, Poisson, read noise) and
  the DNG (encode + atomic write with fsync); median over poses across the workspace;
- the baseline, measured on the same files in the same run: what any consumer of a
  frame pays, `rawpy.imread` + a linear demosaic (`postprocess`, 16-bit, linear);
- the capture time at downscale 8 and 2, to show how it scales with pixel count.

Target: one default capture well under 1 s.

Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_camera.py` (or `make bench`).
"""

from __future__ import annotations

import os
import statistics
import time

import rawpy

from btfrig.atomic_file import write_atomic
from btfrig.rig import load_rig
from btfrig_sim.camera import SyntheticCamera
from btfrig_sim.camera import dng
from btfrig_sim.camera.sensor import mosaic
from tests.bench.report import write_section

POSES = [
    {"S1": 0.0, "S2": 0.0, "S3": 0.0, "S4": 30.0},
    {"S1": 25.0, "S2": -15.0, "S3": 40.0, "S4": 45.0},
    {"S1": -40.0, "S2": 30.0, "S3": -120.0, "S4": 60.0},
    {"S1": 60.0, "S2": 10.0, "S3": 200.0, "S4": 75.0},
    {"S1": -70.0, "S2": -50.0, "S3": 300.0, "S4": 120.0},
    {"S1": 10.0, "S2": 70.0, "S3": 90.0, "S4": 150.0},
]


def _timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def _cpu_timed(fn):
    t = time.process_time()
    fn()
    return time.process_time() - t


def test_camera_benchmark(tmp_path):
    rig = load_rig()
    cam, t_init = _timed(lambda: SyntheticCamera(rig, tmp_path / "ds4", seed=0))
    cam.capture(POSES[0], True, 0.0)  # warm caches (first-call allocations)

    render, sensor, write, total, decode, cpu = [], [], [], [], [], []
    load_before = os.getloadavg()[0]
    for k, joints in enumerate(POSES):
        scene = cam._sample_scene(joints, True)
        rates, t_r = _timed(lambda: cam.render_rates(scene))
        raw, t_s = _timed(lambda: cam.sensor.expose(mosaic(rates), cam.exposure_s, cam.temperature_c, 1000 + k))

        def encode_and_write():
            data = dng.encode_dng(
                raw, black_level=600, white_level=15520, exposure_s=cam.exposure_s, sim_time_s=k,
                model="bench", colour=cam.colour, focal_length_mm=105, description={"k": k},
            )
            write_atomic(tmp_path / f"bench_{k}.dng", data)

        _, t_w = _timed(encode_and_write)
        path, t_c = _timed(lambda: cam.capture(joints, True, float(k)))
        cpu.append(_cpu_timed(lambda: cam.capture(joints, True, float(k) + 0.5)))

        def decode_frame():
            with rawpy.imread(str(path)) as r:
                return r.postprocess(
                    demosaic_algorithm=rawpy.DemosaicAlgorithm.LINEAR, gamma=(1, 1), no_auto_bright=True,
                    output_bps=16, user_flip=0,
                )

        _, t_d = _timed(decode_frame)
        render.append(t_r)
        sensor.append(t_s)
        write.append(t_w)
        total.append(t_c)
        decode.append(t_d)

    med = statistics.median
    scaling = {}
    for ds in (8, 2):
        c = SyntheticCamera(rig, tmp_path / f"ds{ds}", seed=0, downscale=ds)
        c.capture(POSES[1], True, 0.0)
        scaling[ds] = (c.intrinsics.width, c.intrinsics.height, min(_timed(lambda: c.capture(POSES[1], True, 1.0))[1] for _ in range(2)))

    w, h = cam.intrinsics.width, cam.intrinsics.height
    md = [
        "## Synthetic camera (`tests/bench/bench_camera.py`)",
        "",
        f"One capture of the sample holder ({w} × {h}, downscale 4; median over {len(POSES)} poses across the workspace).",
        "",
        "| stage | time | share |",
        "|---|---|---|",
        f"| render (rays → radiance, fabric ray march, colour, blur) | {med(render) * 1000:.0f} ms | {med(render) / med(total):.0%} |",
        f"| sensor (mosaic, Poisson, read noise, dark current) | {med(sensor) * 1000:.0f} ms | {med(sensor) / med(total):.0%} |",
        f"| DNG encode + atomic write (fsync) | {med(write) * 1000:.0f} ms | {med(write) / med(total):.0%} |",
        f"| **whole `capture()`** | **{med(total) * 1000:.0f} ms** (CPU {med(cpu) * 1000:.0f} ms) | target < 1000 ms |",
        f"| baseline: `rawpy.imread` + linear demosaic of the same frame | {med(decode) * 1000:.0f} ms | capture / decode = **{med(total) / med(decode):.1f}×** |",
        "",
        f"Construction (rays, undistortion, textures, horizon map; once): {t_init:.2f} s.",
        "",
        f"Wall times on a shared machine: load average {load_before:.1f} before and {os.getloadavg()[0]:.1f} after the run "
        f"({os.cpu_count()} cores); the CPU time and the ratio to the decode baseline are the steadier figures.",
        "",
        "| downscale | image | capture |",
        "|---|---|---|",
        f"| 8 | {scaling[8][0]} × {scaling[8][1]} | {scaling[8][2] * 1000:.0f} ms |",
        f"| 4 (default) | {w} × {h} | {med(total) * 1000:.0f} ms |",
        f"| 2 | {scaling[2][0]} × {scaling[2][1]} | {scaling[2][2] * 1000:.0f} ms |",
        "",
        "Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_camera.py`.",
    ]
    write_section("camera", "\n".join(md))
    print("\n".join(md))
    assert med(total) < 1.0, f"default capture took {med(total):.2f} s"
