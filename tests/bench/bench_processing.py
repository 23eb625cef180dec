"""Processing benchmark: one 24 MP RAW through every step, against rawpy's decode alone.

Figures, all from one run (the "processing" section of docs/benchmarks.md):

- baseline: `rawpy.imread` + `postprocess` to linear 16-bit (LINEAR demosaic, unit
  white balance, no gamma) of the same full-size 6016 × 4016 DNG: what merely decoding
  the frame costs;
- ours: `process_frame` (read the mosaic, entropy-scaled dark subtraction with the
  hot-pixel repair, marker search and refinement, flat field, colour, undistortion and
  registration into a 1024² normtexture, the tileable 256² crop) plus writing both into
  a textures.zarr chunk; median of the repeats, interleaved with the baseline's;
- the rig's time per capture (filipA × filipA plan: motion + exposure + card write per
  capture), which processing must stay under so a session never waits for it;
- peak resident memory (VmHWM) of a fresh process that processes the frame once and five
  times: the same, so memory does not grow with the number of frames.

Targets: ours ≤ 1.5 × the baseline, and its CPU seconds < the rig's time per capture.

The frame comes from the synthetic camera at full size; the calibration is the camera's
own (true intrinsics and pose, a unit flat field and colour matrix) since
only the time is measured here; accuracy is tests/test_processing_sim.py's job.

Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_processing.py`.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import rawpy

from btfrig.planning.kinematics import sample_rotation
from btfrig.processing.calibration import Calibration
from btfrig.processing.colour import ColourCalibration
from btfrig.processing.dark import master_dark
from btfrig.processing.flat import FlatField
from btfrig.processing.frame import process_frame
from btfrig.processing.geometry import GeometryCalibration
from btfrig.processing.raw import read_mosaic
from btfrig.processing.registration import HolderMarkers
from btfrig.processing.store import open_store, write_capture
from btfrig.rig import load_rig
from tests.bench.report import write_section
from tests.processing_sim import make_plan

REPEATS = 3
POSE = {"S1": 20.0, "S2": -15.0, "S3": 30.0, "S4": 45.0}

# The probe reads its own high-water mark (VmHWM) from /proc: getrusage's ru_maxrss of a
# child started from this process carries over the parent's peak (Linux keeps it across
# fork and exec), and this one rendered a 24 MP frame: that is where the 2.9 GB once
# reported came from. Figures: after loading the inputs, after one frame, after four more.
MEMORY_PROBE = """
import pickle, re, sys, json
from btfrig.processing.frame import process_frame
def hwm():
    return int(re.search(r"VmHWM:\\s+(\\d+)", open("/proc/self/status").read()).group(1)) / 1024
args = pickle.load(open(sys.argv[1], "rb"))
peaks = [hwm()]
for n in (1, 4):
    for _ in range(n):
        process_frame(args["path"], args["cal"], **args["kw"])
    peaks.append(hwm())
print(json.dumps(peaks))
"""


def _calibration(cam) -> Calibration:
    rvec, tvec = cam.pose.rvec_tvec
    geo = GeometryCalibration(cam.camera_matrix, cam.dist_coeffs, cam.intrinsics.width, cam.intrinsics.height, 0.0, 0, 1.0,
                              world_to_camera_rvec=np.asarray(rvec).ravel(), world_to_camera_tvec=np.asarray(tvec).ravel())
    n = 15  # order-4 polynomial terms: a plain cos⁴-like bowl
    coef = np.zeros((3, n))
    coef[:, 0] = 1.0
    flat = FlatField(coef, 4, cam.intrinsics.width, cam.intrinsics.height, np.array([9000.0, 18000.0, 12800.0]), 0.0)
    colour = ColourCalibration(np.eye(3), np.zeros(24))
    return Calibration(geo, flat, np.array([18000.0, 36000.0, 25600.0]), colour, None, "bench", "bench")


def test_processing_speed_24mp(tmp_path):
    from btfrig_sim.camera import SyntheticCamera

    rig = load_rig()
    cam = SyntheticCamera(rig, tmp_path / "raw", seed=0, downscale=1)
    darks = [cam.capture_dark(float(k)) for k in range(2)]
    frame = cam.capture(POSE, True, 10.0)
    dark = master_dark([read_mosaic(p).data for p in darks], exposure_s=rig.camera.exposure_s)
    cal = _calibration(cam)
    del cam
    kw = dict(markers=HolderMarkers.from_rig(rig), sample_rotation_world=sample_rotation(rig, POSE),
              exposure_s=rig.camera.exposure_s, dark=dark)
    store_path = tmp_path / "textures.zarr"
    store = open_store(store_path, captures=1, size=1024, tile_size=256, joints=list(rig.joints), attrs={})

    def baseline():
        with rawpy.imread(str(frame)) as raw:
            raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16, user_flip=0,
                            output_color=rawpy.ColorSpace.raw, user_wb=[1.0, 1.0, 1.0, 1.0],
                            demosaic_algorithm=rawpy.DemosaicAlgorithm.LINEAR)

    def ours():
        r = process_frame(frame, cal, **kw)
        write_capture(store, store_path, 0, r.normtexture, r.tile)
        return r

    base_t, ours_t, ours_cpu = [], [], []
    ours()  # warm-up: imports, OpenCV's first calls
    baseline()
    result = None
    for _ in range(REPEATS):
        t = time.perf_counter()
        baseline()
        base_t.append(time.perf_counter() - t)
        t, c = time.perf_counter(), time.process_time()
        result = ours()
        ours_t.append(time.perf_counter() - t)
        ours_cpu.append(time.process_time() - c)
    base, mine, cpu = statistics.median(base_t), statistics.median(ours_t), statistics.median(ours_cpu)
    load = os.getloadavg()[0]

    from btfrig.planning.plan_file import load_plan

    plan = load_plan(make_plan(tmp_path))
    per_capture = plan.total_time_s / len(plan.captures)

    import pickle

    probe = tmp_path / "probe.pkl"
    probe.write_bytes(pickle.dumps({"path": str(frame), "cal": cal, "kw": kw}))
    peaks = json.loads(subprocess.run([sys.executable, "-c", MEMORY_PROBE, str(probe)], check=True,
                                      capture_output=True, text=True).stdout)
    ratio = mine / base
    write_section("processing", f"""## Processing (one 24 MP RAW through every step)

`tests/bench/bench_processing.py`: a 6016 × 4016 DNG from the synthetic camera, median of {REPEATS}
interleaved repeats; registration by {result.info['registration']}, dark K {result.info['dark_k']}.

| | seconds |
|---|---|
| baseline: rawpy imread + linear 16-bit postprocess | {base:.2f} |
| every step (decode, dark, markers, flat, colour, undistort + register, tile, zarr chunk) | {mine:.2f} |
| ratio (target ≤ 1.5) | {ratio:.2f} |
| every step, CPU seconds (all threads) | {cpu:.2f} |
| the rig's time per capture, filipA × filipA plan (motion + exposure + card write) | {per_capture:.2f} |

Load average during the run: {load:.1f} on {os.cpu_count()} cores. Wall times stretch with the load (both sides
alike, hence the ratio); the CPU seconds do not, and one core's worth of them per frame is what has to stay
under the rig's time per capture (with a pool of one worker per core there is twice that).

Peak resident memory (VmHWM) of a fresh process: {peaks[0]:.0f} MB with its inputs loaded (the calibration and
the master dark with its pattern: a worker holds them once), {peaks[1]:.0f} MB after processing the frame once,
{peaks[2]:.0f} MB after four more: the frame itself adds {peaks[1] - peaks[0]:.0f} MB at its peak (the 96 MB float
mosaic, LibRaw's buffer while reading, the windows around the sample and the holder). The pipeline keeps at most
2 × workers frames in flight, so a dataset's size does not change this.
Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_processing.py`.
""")
    print(f"processing: baseline {base:.2f} s, ours {mine:.2f} s (cpu {cpu:.2f} s), ratio {ratio:.2f}, rig {per_capture:.2f} s/capture, peak {peaks}")
    assert ratio <= 1.5
    assert cpu < per_capture
    assert peaks[2] < peaks[1] * 1.1
    assert peaks[1] - peaks[0] < 600  # MB for one 24 MP frame (about 390 measured on 2026-12-20)

