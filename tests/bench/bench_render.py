"""Renderer benchmark: 1920 × 1080 frames of the pre-scan, against the plain NumPy renderer.

Figures, all from one run (the "render" section of docs/benchmarks.md):

- the 484-capture pre-scan (azari22², the synthetic fabric's truth at 256² from
  `btfrig_sim.truth`, kept in build/bench/ once written, read from its textures.zarr like
  any dataset) on the default sphere scene at 1920 × 1080: the first frame (casts the
  rays, reads every image it needs and builds its mip atlas), a frame of a new BTF object
  over the same images (what each of the study's renders costs once the images are in),
  then the median of 5 frames;
- the plain NumPy renderer (`btfrig.render.reference`) on the same BTF and scene, in the
  same run: the ratio, and how far the two frames differ;
- the full 6561-capture set (ubo81², a store of the same layout whose tiles are the
  pre-scan's truth tiles, scaled per capture) rendered in a fresh child process: how many
  images it read of the 6561 (each read counted at the store), and its peak resident
  memory by VmHWM (a child's ru_maxrss would inherit this process's peak).

Targets: a frame under 1 s on this 2-core machine; at least 10 × the reference and
agreeing with it; the full set reads only the images it uses, peak memory under 3 GB.
The machine is shared by several engineers: the load average is reported with the times.

Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_render.py`.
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
import pytest

from btfrig.planning.schemes import product
from btfrig.render import Scene, open_btf, render
from btfrig.render.reference import render_reference
from tests.bench.report import write_section

TRUTH_CACHE = Path(__file__).resolve().parents[2] / "build" / "bench"

pytestmark = pytest.mark.bench

FRAMES = 5
TARGET_S = 1.0
MEMORY_LIMIT_MB = 3 * 1024

CHILD = """
import json, re, sys
from btfrig.render import Scene, open_btf, render
btf = open_btf(sys.argv[1])
reads = []
inner = btf._source.read
btf._source.read = lambda k: reads.append(k) or inner(k)
frame = render(btf, Scene.sphere())
hwm = int(re.search(r"VmHWM:\\s+(\\d+)", open("/proc/self/status").read()).group(1)) / 1024
print(json.dumps({"reads": len(reads), "distinct": len(set(reads)), "used": frame.stats["images_used"],
                  "images": len(btf), "hwm_mb": hwm, "mean": float(frame.radiance[frame.mask].mean())}))
"""


def _full_store(path, tiles) -> None:
    """A 6561-capture texture store of the processed layout (the tiles cycled, scaled)."""
    import zarr

    pairs = product("ubo81:ubo81").pairs()
    n, size = len(pairs), tiles.shape[1]
    root = zarr.open_group(str(path), mode="w")
    arr = root.create_array("tiles", shape=(n, size, size, 3), chunks=(1, size, size, 3), dtype="float16")
    for k in range(n):
        arr[k] = (tiles[k % len(tiles)] * (0.8 + 0.4 * (k % 7) / 6)).astype(np.float16)
    root.create_array("angles_deg", data=pairs, chunks=(n, 4))
    root.create_array("processed", data=np.ones(n, np.uint8), chunks=(n,))


def _prescan_truth() -> tuple[Path, str]:
    """The pre-scan's truth at 256², written once into build/ (it is deterministic) and reused."""
    from btfrig_sim.truth import write_truth

    path = TRUTH_CACHE / "truth-azari22-256"
    if path.exists():
        return path, "reused from an earlier run"
    t = time.perf_counter()
    write_truth(path, product("azari22:azari22").pairs(), size=256, product="azari22:azari22")
    return path, f"writing it took {time.perf_counter() - t:.0f} s"


def test_render_speed_and_memory(tmp_path):
    truth, truth_note = _prescan_truth()
    scene = Scene.sphere()
    btf = open_btf(truth)
    load = [os.getloadavg()[0]]
    t = time.perf_counter()
    first = render(btf, scene)
    first_s = time.perf_counter() - t
    # A new BTF object over the same images: the interpolator is rebuilt, the atlases are the source's.
    t = time.perf_counter()
    render(btf.subset(np.arange(len(btf))), scene)
    fresh_s = time.perf_counter() - t
    times, cpu = [], []
    for _ in range(FRAMES):
        t, c = time.perf_counter(), time.process_time()
        frame = render(btf, scene)
        times.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    load.append(os.getloadavg()[0])
    median = statistics.median(times)
    t, c = time.perf_counter(), time.process_time()
    reference, mask = render_reference(btf, scene)
    reference_s, reference_cpu = time.perf_counter() - t, time.process_time() - c
    load.append(os.getloadavg()[0])
    assert np.array_equal(mask, frame.mask) and np.array_equal(first.radiance, frame.radiance)
    diff = np.abs(frame.radiance - reference)
    peak = float(reference.max())
    max_rel, mean_rel = float(diff.max() / peak), float(diff[mask].mean() / peak)
    ratio = reference_s / median

    tiles = np.stack([btf.image(k) for k in range(len(btf))])
    _full_store(tmp_path / "full" / "textures.zarr", tiles)
    done = subprocess.run([sys.executable, "-c", CHILD, str(tmp_path / "full")], capture_output=True, text=True,
                          timeout=1800)
    assert done.returncode == 0, done.stderr
    full = json.loads(done.stdout.strip().splitlines()[-1])

    write_section("render", f"""## Renderer (`btfrig.render`)

One 1920 × 1080 frame of the default sphere scene ({frame.stats['pixels']} pixels on the surface,
{frame.stats['taps']} taps) from the 484-capture pre-scan at 256² (the synthetic truth, read
from its textures.zarr; {truth_note}):

| what | wall time |
|---|---|
| first frame: casts the rays, builds the interpolator, reads {first.stats['images_used']} images and builds their mip atlases | {first_s:.2f} s |
| a new BTF object over the same images (interpolator rebuilt; rays and atlases cached) | {fresh_s:.2f} s |
| a frame, median of {FRAMES} (rays, interpolator and atlases cached: weights and lookups redone) | {median:.2f} s (target {TARGET_S:.0f} s: {'met' if median < TARGET_S else 'NOT met'}) |
| plain NumPy reference (`btfrig.render.reference`), same BTF and scene | {reference_s:.1f} s |
| ratio reference / frame | {ratio:.1f} × (target ≥ 10 ×: {'met' if ratio >= 10 else 'NOT met'}) |

CPU seconds (this process, all threads), less sensitive to the load than the wall time: a
frame {statistics.median(cpu):.2f} CPU-s (median), the reference {reference_cpu:.1f} CPU-s.

The two frames agree: the largest difference is {max_rel:.3%} of the brightest pixel, the
mean {mean_rel:.5%}.
Load average during the run: {', '.join(f'{x:.1f}' for x in load)} (2 cores, shared).

The full 6561-capture set (ubo81², same layout) in a fresh process: it read
{full['distinct']} of its {full['images']} images ({full['reads']} reads, {full['used']} used by the frame), peak memory
{full['hwm_mb']:.0f} MB by VmHWM (target under {MEMORY_LIMIT_MB} MB).

Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_render.py`.
""")
    print(f"render: first {first_s:.2f} s, median {median:.2f} s, reference {reference_s:.1f} s, ratio {ratio:.1f}, "
          f"agree max {max_rel:.2%} mean {mean_rel:.4%}; full set {full}; load {load}")
    # Correctness is asserted; the speed targets are reported (met or NOT met) with the load.
    assert max_rel < 1e-3 and mean_rel < 1e-4
    assert full["reads"] == full["distinct"] == full["used"] < full["images"]
    assert full["hwm_mb"] < MEMORY_LIMIT_MB
