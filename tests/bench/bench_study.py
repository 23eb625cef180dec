"""Benchmark: the whole sampling study on the 484-capture pre-scan at 256², 1920 × 1080.

The pre-scan is the synthetic corduroy's ground truth at azari22 × azari22, 256² tiles
(`btfrig sim truth`, written before the clock starts). The study is `run_study` as
`btfrig study` runs it: plans, 5 renders, 4 comparisons with every metric (VDP,
VABIQM, SSIM), the report folder. Target (issue 18): ready within 60 s of its start.

The baseline, measured in the same run on the same data, is the study's irreducible
work done once by hand: one render of the pre-scan plus one comparison with every
metric; the study should cost about 5 renders + 4 comparisons of it, and the ratio
says how much the study adds (derivations, reconstructions, plans, the report).
Rerun: ``.venv/bin/python -m pytest -q -s tests/bench/bench_study.py``.
"""

from __future__ import annotations

import os
import time

import pytest

from tests.bench.report import write_section

pytestmark = pytest.mark.bench

TARGET_S = 60.0


def test_the_whole_study_within_a_minute(tmp_path):
    from btfrig.planning.schemes import product
    from btfrig.render import open_btf, render
    from btfrig.render.scene import Scene
    from btfrig.study import run_study
    from btfrig.study.compare import compare
    from btfrig_sim.truth import write_truth

    truth = write_truth(tmp_path / "prescan", product("azari22:azari22").pairs(), size=256, product="azari22:azari22")
    load_before = os.getloadavg()[0]

    started = time.perf_counter()
    result = run_study(truth, out=tmp_path / "report")
    study_s = time.perf_counter() - started

    t0 = time.perf_counter()
    frame = render(open_btf(truth), Scene.sphere())
    render_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    shown = frame.srgb()
    compare(shown, shown[:, ::-1].copy(), frame.mask)
    compare_s = time.perf_counter() - t0
    baseline_s = 5 * render_s + 4 * compare_s
    load_after = os.getloadavg()[0]

    stages = ", ".join(f"{k.removesuffix('_s')} {v:.1f} s" for k, v in result.timings_s.items() if k != "total_s")
    rows = "\n".join(
        f"| {d.name} | {d.captures} | {d.captured} / {d.reconstructed} | {d.texture_shape[0]}² | "
        f"{d.figures['vdp_p75_share']:.4f} | {d.figures['vabiqm_p75_share']:.4f} | {d.figures['ssim']:.4f} | "
        f"{d.saved_time_s / 3600:.3f} h |" for d in result.databases)
    write_section("study", f"""## The sampling study (tests/bench/bench_study.py)

The whole study (`run_study`, as `btfrig study` runs it) on the 484-capture azari22 × azari22
ground truth of the synthetic corduroy at 256², 1920 × 1080, every metric and the report:
**{study_s:.1f} s** (target {TARGET_S:.0f} s; load average {load_before:.1f} before, {load_after:.1f} after).
Stages: {stages}.

Baseline in the same run: one render of the pre-scan {render_s:.2f} s, one comparison with
VDP + VABIQM + SSIM {compare_s:.2f} s; 5 renders + 4 comparisons = {baseline_s:.1f} s, so the study
costs **{study_s / baseline_s:.2f}×** its irreducible work (the rest: reconstructing the reduced
directions, the plans, the report).

| database | captures | held / reconstructed | texture | VDP share | VABIQM share | SSIM | saves |
|---|---|---|---|---|---|---|---|
{rows}

Chosen at the default threshold ({result.threshold}): **{result.chosen}**.

Rerun: `.venv/bin/python -m pytest -q -s tests/bench/bench_study.py`.
""")
    print(f"study {study_s:.1f} s, baseline {baseline_s:.1f} s, chosen {result.chosen}; {stages}")
    assert study_s < TARGET_S, f"the study took {study_s:.1f} s (load {load_after:.1f}); target {TARGET_S} s"
