"""`btfrig study --search`: greedy removal of the pre-scan's directions (docs/study.md, "The search")."""

from __future__ import annotations

import json

import pytest

from btfrig.cli import main
from btfrig.render import render
from btfrig.study import run_study
from btfrig.study.compare import compare

from tests.study_truth import truth_btf
from tests.test_study import small_scene

THRESHOLD = 0.5  # lenient, so that a few removals pass on the small frame
SCENE = small_scene().model_copy(update={"resolution": (160, 96)})  # the VDP alone judges: 32 px a side will do


@pytest.fixture(scope="module")
def searched(tmp_path_factory):
    prescan = truth_btf("azari22:azari22", size=16)
    out = tmp_path_factory.mktemp("search") / "report"
    result = run_study(prescan, scene=SCENE, out=out, threshold=THRESHOLD, candidates=(), search=True,
                       search_steps=3)
    return prescan, result, out


def test_each_step_removes_a_direction_and_stays_under_the_threshold(searched):
    _, result, _ = searched
    found = result.search
    curve = found["curve"]
    assert curve[0] == {"captures": 484, "vdp_p75_share": 0.0, "removed": None}
    assert found["evaluations"] >= 22 + 22  # every light and every view judged once at the start
    assert 1 <= len(curve) - 1 <= 3
    for before, after in zip(curve, curve[1:]):
        # a light goes with each kept view, a view with each kept light
        assert after["captures"] < before["captures"]
        assert after["vdp_p75_share"] < THRESHOLD
    removed = {(c["removed"]["kind"], c["removed"]["index"]) for c in curve[1:]}
    assert len(removed) == len(curve) - 1  # never the same direction twice
    assert found["lights"] * found["views"] == curve[-1]["captures"]
    assert found["stopped"]


def test_the_curve_says_what_the_kept_directions_show(searched):
    prescan, result, out = searched
    kept = result.search["images"]
    assert len(kept) == result.search["captures"] == len(json.loads((out / "report.json").read_text())["search"]["images"])
    reference = render(prescan, SCENE)
    test = render(prescan.subset(kept), SCENE)
    share = compare(reference.srgb(), test.srgb(), reference.mask, metrics=("vdp",)).vdp_p75_share
    assert share == pytest.approx(result.search["vdp_p75_share"], abs=1e-12)


def test_btfrig_plan_takes_the_scheme_files_it_writes(searched, capsys):
    _, result, out = searched
    spec = f"{out}/search-lights.yaml:{out}/search-views.yaml"
    assert main(["plan", "--scheme", spec, "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["captures"] == result.search["captures"]
    assert "search-lights.yaml" in (out / "index.html").read_text() and "<svg" in (out / "index.html").read_text()
