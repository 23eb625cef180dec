"""Benchmark: VDP, VABIQM and saliency on a 1920x1080 colour pair, with same-run baselines.

- VDP (default model, HDR-VDP-2/3): target under 1 s. Also the Daly-style model in the
  same run. Compared with (a) the thesis's MATLAB VDP, 7.256 s for the sofa
  pair (Azari 2018, tables 6.6 and 7.3; a 6-core Xeon, another machine, so only
  indicative; its VABIQM took 0.984 s on the same pair), (b) the
  bare frequency-domain CSF filtering of the same pair (two forward and two inverse
  full-size DFTs with one CSF multiply: the floor any FFT-based VDP pays), and (c)
  `btfrig.iqm.ssim` on the same pair.
- VABIQM with a quarter of the image selected (the centre quarter), saliency of the
  reference included: target faster than the VDP. Also the default saliency-derived
  selection, end to end.
- Saliency: target under 0.2 s; OpenCV's spectral-residual saliency (Hou and Zhang 2007,
  computed on a 64x64 thumbnail) and fine-grained saliency (Montabone and Soto 2010, full
  resolution) run in the same process as reference points for what a saliency map costs.

Times are the best of five rounds in which every measure runs once in turn (the machine
is shared; all see the same load). Rerun:
``.venv/bin/python -m pytest -q -s tests/bench/bench_iqm_vdp.py``.
"""

from __future__ import annotations

import os
import time

import cv2
import numpy as np
import pytest

from btfrig.iqm import saliency, ssim, vabiqm, vdp
from btfrig.iqm.csf import barten_sensitivity
from btfrig.iqm.display import Display
from tests.bench.report import write_section

pytestmark = pytest.mark.bench

THESIS_VDP_SECONDS = 7.256  # sofa pair, tables 6.6 and 7.3
THESIS_VABIQM_SECONDS = 0.984
VDP_TARGET_S = 1.0
SALIENCY_TARGET_S = 0.2


def colour_jpeg_pair(shape=(1080, 1920), seed=11) -> tuple[np.ndarray, np.ndarray]:
    """A textured 8-bit RGB image (coloured noise at several scales) and its JPEG at quality 90."""
    rng = np.random.default_rng(seed)
    h, w = shape
    image = np.linspace(60.0, 190.0, w)[None, :, None].repeat(h, axis=0).repeat(3, axis=2)
    for sigma, amplitude in ((1.0, 10.0), (4.0, 22.0), (16.0, 35.0), (64.0, 30.0)):
        layer = cv2.GaussianBlur(rng.standard_normal((h, w, 3)), (0, 0), sigma)
        image += amplitude * layer / layer.std()
    reference = np.clip(image, 0, 255).astype(np.uint8)
    ok, encoded = cv2.imencode(".jpg", reference, [cv2.IMWRITE_JPEG_QUALITY, 90])
    assert ok
    return reference, cv2.imdecode(encoded, cv2.IMREAD_UNCHANGED)


def csf_filtering(reference: np.ndarray, test: np.ndarray, ppd: float) -> tuple[np.ndarray, np.ndarray]:
    """The minimal FFT-based CSF step: luminance, DFT, CSF multiply, inverse DFT, both images."""
    display = Display()
    out = []
    frequency = None
    for image in (reference, test):
        lum = display.luminance(image)
        spectrum = cv2.dft(lum, flags=cv2.DFT_COMPLEX_OUTPUT)
        if frequency is None:
            fy = np.fft.fftfreq(lum.shape[0]).astype(np.float32)[:, None]
            fx = np.fft.fftfreq(lum.shape[1]).astype(np.float32)[None, :]
            csf = barten_sensitivity(np.sqrt(fy * fy + fx * fx) * np.float32(ppd), float(lum.mean()))
        spectrum *= csf[:, :, None]
        out.append(cv2.dft(spectrum, flags=cv2.DFT_INVERSE | cv2.DFT_SCALE | cv2.DFT_REAL_OUTPUT))
    return out[0], out[1]


def best_times(functions: dict, repeats: int) -> dict:
    """Best time of each function, run in turn, so that all see the same machine load."""
    times = {name: [] for name in functions}
    for _ in range(repeats):
        for name, function in functions.items():
            start = time.perf_counter()
            function()
            times[name].append(time.perf_counter() - start)
    return {name: min(values) for name, values in times.items()}


def one_thread_cpu_times(functions: list, repeats: int) -> list[float]:
    """Least CPU time of each function with OpenCV on one thread: what a call costs the
    machine, which other jobs on a shared machine do not inflate as they do wall time."""
    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        times = [[] for _ in functions]
        for _ in range(repeats):
            for k, function in enumerate(functions):
                start = time.process_time()
                function()
                times[k].append(time.process_time() - start)
    finally:
        cv2.setNumThreads(threads)
    return [min(values) for values in times]


def test_bench_iqm_vdp():
    reference, test = colour_jpeg_pair()
    height, width = reference.shape[:2]
    ppd = Display().pixels_per_degree()

    start = time.perf_counter()
    full = vdp(reference, test)  # first call: builds and caches the filter bank for this size
    t_vdp_cold = time.perf_counter() - start
    grey_ref, grey_test = (cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in (reference, test))  # ssim is grey-only

    quarter = np.zeros((height, width), bool)
    quarter[height // 4:3 * height // 4, width // 4:3 * width // 4] = True

    def vabiqm_quarter():
        saliency(reference)  # the location map's cost, as VABIQM pays it
        return vabiqm(reference, test, location_map=quarter)

    vab = vabiqm_quarter()
    vab_auto = vabiqm(reference, test)
    spectral = cv2.saliency.StaticSaliencySpectralResidual_create()
    fine = cv2.saliency.StaticSaliencyFineGrained_create()
    bgr = np.ascontiguousarray(reference[:, :, ::-1])
    best = best_times({
        "vdp": lambda: vdp(reference, test),
        "daly": lambda: vdp(reference, test, model="daly"),
        "csf": lambda: csf_filtering(reference, test, ppd),
        "ssim": lambda: ssim(grey_ref, grey_test),
        "vabiqm": vabiqm_quarter,
        "vabiqm_auto": lambda: vabiqm(reference, test),
        "saliency": lambda: saliency(reference),
        "spectral": lambda: spectral.computeSaliency(bgr),
        "fine": lambda: fine.computeSaliency(bgr),
    }, repeats=5)
    t_vdp, t_csf, t_ssim, t_daly = best["vdp"], best["csf"], best["ssim"], best["daly"]
    t_vab, t_vab_auto = best["vabiqm"], best["vabiqm_auto"]
    t_sal, t_spectral, t_fine = best["saliency"], best["spectral"], best["fine"]
    cpu_sal, cpu_fine = one_thread_cpu_times([lambda: saliency(reference), lambda: fine.computeSaliency(bgr)],
                                             repeats=5)
    load = os.getloadavg()[0]  # the machine is shared: the same-run ratios are what carries over

    # VABIQM pools over the selected pixels; its per-pixel visibility S is the full image's
    mismatch = np.abs(vab.visibility_map[quarter] - full.visibility_map[quarter]) / full.visibility_map[quarter].max()
    write_section(
        "iqm-vdp",
        f"""## VDP, VABIQM and saliency (`tests/bench/bench_iqm_vdp.py`)

A 1920×1080 8-bit RGB textured image against its JPEG (quality 90), default viewing
conditions (24-inch 1920×1080 display at 0.7 m, {ppd:.1f} px/degree); best of five
rounds, each measure once per round in turn. Load average (1 min) at the end of the run:
{load:.1f} on {os.cpu_count()} cores; under load every time grows, so read the same-run ratios.

| measure | time | compared with | its time | ratio | target |
|---|---|---|---|---|---|
| `vdp` (warm) | **{t_vdp * 1e3:.0f} ms** | thesis MATLAB VDP, sofa pair (tables 6.6, 7.3; 6-core Xeon) | {THESIS_VDP_SECONDS:.2f} s | {THESIS_VDP_SECONDS / t_vdp:.1f}× faster | < {VDP_TARGET_S:g} s |
| `vdp` (warm) | {t_vdp * 1e3:.0f} ms | bare FFT CSF filtering of the pair (same run) | {t_csf * 1e3:.0f} ms | {t_vdp / t_csf:.1f}× that floor | |
| `vdp` (warm) | {t_vdp * 1e3:.0f} ms | `btfrig.iqm.ssim` on the grey pair (same run) | {t_ssim * 1e3:.0f} ms | {t_vdp / t_ssim:.1f}× SSIM's time | |
| `vdp`, first call for this size (builds the filter bank) | {t_vdp_cold * 1e3:.0f} ms | | | | |
| `vdp(model="daly")`, the Daly-style model | {t_daly * 1e3:.0f} ms | `vdp` (same run) | {t_vdp * 1e3:.0f} ms | {t_vdp / t_daly:.2f}× its time | |
| `vabiqm`, centre quarter selected, saliency included | **{t_vab * 1e3:.0f} ms** | `vdp` (same run) | {t_vdp * 1e3:.0f} ms | **{t_vdp / t_vab:.2f}× faster** | faster than `vdp` |
| `vabiqm`, centre quarter | {t_vab * 1e3:.0f} ms | thesis VABIQM, sofa pair (table 7.3) | {THESIS_VABIQM_SECONDS:.3f} s | {THESIS_VABIQM_SECONDS / t_vab:.1f}× faster | |
| `vabiqm`, saliency-derived selection ({vab_auto.selected_share:.0%} selected, {vab_auto.processed_share:.0%} processed) | {t_vab_auto * 1e3:.0f} ms | `vdp` (same run) | {t_vdp * 1e3:.0f} ms | {t_vdp / t_vab_auto:.2f}× | |
| `saliency` (Itti-Koch as the SaliencyToolbox builds it, 42 feature maps) | **{t_sal * 1e3:.0f} ms** | OpenCV spectral residual (64×64 thumbnail) | {t_spectral * 1e3:.1f} ms | {t_sal / t_spectral:.0f}× its time | < {SALIENCY_TARGET_S * 1e3:.0f} ms |
| `saliency` | {t_sal * 1e3:.0f} ms | OpenCV fine-grained (full resolution) | {t_fine * 1e3:.0f} ms | {t_fine / t_sal:.1f}× faster | |
| `saliency`, CPU time with OpenCV on one thread | {cpu_sal * 1e3:.0f} ms | OpenCV fine-grained, one thread | {cpu_fine * 1e3:.0f} ms | {cpu_fine / cpu_sal:.1f}× faster | |

Results on this pair: VDP P > 0.75 on {full.p75_share:.1%} of the pixels, P > 0.95 on
{full.p95_share:.1%}. VABIQM on the quarter: P > 0.75 on {vab.p75_share:.1%} of the selected
pixels ({vab.processed_share:.0%} of the image processed; pooled over the selection); against
the full VDP on those pixels the per-pixel visibility S differs by {mismatch.mean():.4f} of its
maximum on average (99th percentile {np.percentile(mismatch, 99):.4f}).

Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_iqm_vdp.py`.""",
    )
    print(f"vdp {t_vdp:.3f}s (cold {t_vdp_cold:.3f}s), csf {t_csf:.3f}s, ssim {t_ssim:.3f}s, "
          f"vabiqm quarter {t_vab:.3f}s, auto {t_vab_auto:.3f}s, saliency {t_sal:.3f}s (cpu {cpu_sal:.3f}s), "
          f"spectral {t_spectral:.4f}s, fine {t_fine:.3f}s")
    assert full.probability_map.shape == (height, width)
    assert 0.0 < full.p75_share < 1.0
