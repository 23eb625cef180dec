"""The sampling study on a synthetic fabric with known answers (docs/study.md).

The pre-scan is the fabric's BTF at the planned achieved azari22 × azari22 directions
(tests/study_truth.py), rendered at a small frame so that each study takes seconds.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from btfrig.study import Candidate, StudyError, run_study
from btfrig.study.candidates import CANDIDATES, match_pairs, planned_pairs
from btfrig.study.report import load_report

from tests.study_truth import planned_directions, truth_btf

FRAME = (384, 256)  # the smallest frame VABIQM's saliency pyramid takes


def small_scene(shape: str = "sphere", **changes):
    from btfrig.render.scene import Scene

    scene = Scene.sphere() if shape == "sphere" else Scene.patch()
    return scene.model_copy(update={"resolution": FRAME, **changes})


@pytest.fixture(scope="module")
def prescan():
    return truth_btf("azari22:azari22", size=128)


# Beside the thesis's four, the databases of the known answers: the pre-scan itself, a
# quarter of its texture resolution (BTF-R is the half), and filipA views with all the
# azari22 lights (between BTF-A's filipA lights and the pre-scan's).
SAME = Candidate("same", "azari22:azari22")
QUARTER = Candidate("quarter", "azari22:azari22", 4)
LIGHTS_22_VIEWS_A = Candidate("22×A", "azari22:filipA")


@pytest.fixture(scope="module")
def study(prescan, tmp_path_factory):
    out = tmp_path_factory.mktemp("study") / "report"
    # The "ground truth" is the pre-scan itself: a known answer for --truth.
    result = run_study(prescan, scene=small_scene(), out=out, truth=prescan,
                       candidates=(*CANDIDATES, SAME, QUARTER, LIGHTS_22_VIEWS_A))
    return result, out


def figures(result, name: str) -> dict:
    return next(d for d in result.databases if d.name == name).figures


def test_reductions_hold_what_the_prescan_holds_and_reconstruct_the_rest(study):
    result, _ = study
    by_name = {d.name: d for d in result.databases}
    assert [d.name for d in result.databases][:5] == ["BTF", "BTF-A", "BTF-B", "BTF-C", "BTF-R"]
    # filipA's 60° ring at φ 180° is no azari22 direction: the pairs with it are
    # interpolated, the others are the pre-scan's own images.
    a = by_name["BTF-A"]
    assert (a.captures, a.captured + a.reconstructed) == (121, 121)
    assert a.captured >= 90 and a.reconstructed >= 21
    # filipB keeps only the normal and two 75° views of azari22: most of it is interpolated.
    assert by_name["BTF-B"].reconstructed > by_name["BTF-B"].captured
    r = by_name["BTF-R"]
    assert (r.captured, r.reconstructed, r.texture_shape) == (484, 0, (64, 64))
    assert r.texels * 4 == by_name["BTF"].texels


def test_match_takes_a_pair_only_within_the_tolerance():
    light, view = planned_directions("azari22:azari22")
    moved = light.copy()
    moved[:, 0] = np.clip(moved[:, 0] + 0.2, 0, 90)
    assert match_pairs(light, view, moved, view, tolerance_deg=0.25).captured == len(light)
    assert match_pairs(light, view, moved, view, tolerance_deg=0.1).captured < len(light)


def test_acquisition_times_come_from_the_plan_model(study):
    from btfrig.planning.planner import build_plan
    from btfrig.rig import load_rig

    result, _ = study
    by_name = {d.name: d for d in result.databases}
    full = build_plan(load_rig(None), "azari22:azari22").total_time_s
    a = build_plan(load_rig(None), "btf-a").total_time_s
    assert by_name["BTF"].acquisition_time_s == pytest.approx(full)
    assert by_name["BTF-A"].acquisition_time_s == pytest.approx(a)
    assert by_name["BTF-A"].saved_time_s == pytest.approx(full - a)
    assert 0.2 < a / full < 0.35  # the thesis: scheme A takes about a quarter (26 %) of the time
    assert by_name["BTF-R"].saved_time_s == 0.0  # the same captures; only the textures are smaller
    assert by_name["BTF-B"].saved_time_s > 0 and by_name["BTF-C"].saved_time_s > 0


def test_the_prescan_against_itself_shows_nothing(study):
    result, _ = study
    same = next(d for d in result.databases if d.name == "same")
    assert (same.captured, same.reconstructed) == (484, 0)
    assert same.figures == {"vdp_p75_share": 0.0, "vdp_p95_share": 0.0, "vabiqm_p75_share": 0.0, "ssim": 1.0}


def test_halving_the_texture_shows_less_than_quartering_it(study):
    result, _ = study
    half, quarter = figures(result, "BTF-R"), figures(result, "quarter")
    assert quarter["vdp_p75_share"] > 0.0
    assert half["vdp_p75_share"] < quarter["vdp_p75_share"]
    assert half["ssim"] > quarter["ssim"]


def test_keeping_more_directions_of_the_same_set_never_scores_worse(study):
    # filipA lights ⊂ azari22 lights, both with filipA views; then every azari22 view.
    result, _ = study
    nested = [figures(result, n) for n in ("BTF-A", "22×A", "same")]
    shares = [f["vdp_p75_share"] for f in nested]
    ssims = [f["ssim"] for f in nested]
    assert shares[0] >= shares[1] >= shares[2] == 0.0
    assert ssims[0] <= ssims[1] <= ssims[2] == 1.0


def test_against_a_truth_that_is_the_prescan_every_figure_is_the_prescans(study):
    result, out = study
    assert result.databases[0].truth_figures == {"vdp_p75_share": 0.0, "vdp_p95_share": 0.0,
                                                 "vabiqm_p75_share": 0.0, "ssim": 1.0}
    for d in result.databases[1:]:
        assert d.truth_figures == pytest.approx(d.figures, abs=1e-12)
    report = load_report(out)
    assert set(report["images"]["truth_vdp"]) == {d.name for d in result.databases}
    assert "VDP share vs truth" in (out / "index.html").read_text()


def test_the_smallest_database_under_the_threshold_is_chosen(study):
    result, out = study
    report = load_report(out)
    passing = [d for d in report["databases"] if d["passes"]]
    chosen = min(passing, key=lambda d: (d["texels"], d["acquisition_time_s"]))
    assert report["chosen"]["name"] == chosen["name"] == result.chosen
    for d in report["databases"][1:]:
        assert d["passes"] == (d["figures"]["vdp_p75_share"] < report["threshold"])


def test_the_report_holds_every_picture_inline_and_beside_it(study):
    result, out = study
    page = (out / "index.html").read_text()
    report = json.loads((out / "report.json").read_text())
    names = report["images"]
    pictures = [*names["renders"].values(), *names["vdp"].values(), *names["truth_vdp"].values(), names["colour_scale"]]
    for name in pictures:
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert page.count("src='data:image/png;base64,") == len(pictures)
    assert "src='http" not in page and "src='/" not in page  # nothing to fetch
    assert sorted(p.name for p in out.parent.iterdir()) == ["report"]  # no temporary folder left


def test_a_report_folder_that_exists_is_refused_untouched(prescan, tmp_path):
    out = tmp_path / "report"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    with pytest.raises(StudyError, match="exists"):
        run_study(prescan, scene=small_scene(), out=out)
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_a_prescan_too_sparse_for_a_reduction_is_refused_before_anything_is_written(tmp_path):
    sparse = truth_btf("filipA:filipA", size=32)
    with pytest.raises(StudyError, match="too few"):
        run_study(sparse, scene=small_scene(), out=tmp_path / "report")
    assert not (tmp_path / "report").exists()
