"""`btfrig plan --from-study`: the chosen sampling planned, and BTF-R's texture size
carried by the plan into processing (docs/study.md, "From the study to the plan")."""

from __future__ import annotations

import json
import numpy as np
import pytest

from btfrig.cli import main
from btfrig.planning.plan_file import load_plan, save_plan
from btfrig.planning.planner import build_plan
from btfrig.processing.pipeline import texture_sizes
from btfrig.rig import load_rig
from btfrig.study.report import write_report
from btfrig.study.runner import Database, StudyResult, choose

from .processing_sim import RIG_FILE, make_calibration, make_dataset


def a_report(folder, chosen: str):
    """A report folder whose study chose `chosen`: the figures are set so, the pictures
    are small grey frames (this module tests planning from a report, not rendering)."""
    shapes = {"BTF": (256, 256), "BTF-A": (256, 256), "BTF-B": (256, 256), "BTF-C": (256, 256), "BTF-R": (128, 128)}
    products = {"BTF": "azari22:azari22", "BTF-A": "btf-a", "BTF-B": "btf-b", "BTF-C": "btf-c", "BTF-R": "btf-r"}
    captures = {"BTF": 484, "BTF-A": 121, "BTF-B": 121, "BTF-C": 242, "BTF-R": 484}
    databases = []
    for name, product in products.items():
        d = Database(name, product, "azari22", "azari22", shapes[name], captures[name], captures[name], 0, 1000.0)
        d.texels = captures[name] * shapes[name][0] * shapes[name][1]
        d.figures = {"vdp_p75_share": 0.0 if name in ("BTF", chosen) else 0.5, "vdp_p95_share": 0.0,
                     "vabiqm_p75_share": 0.0, "ssim": 1.0}
        databases.append(d)
    assert choose(databases, 0.01) == chosen
    grey = np.full((64, 96, 3), 128, np.uint8)
    result = StudyResult("pre-scan", {"shape": "sphere"}, 0.01, 0.25, databases, chosen,
                         {d.name: grey for d in databases}, {d.name: np.zeros((64, 96), np.float32)
                                                             for d in databases[1:]}, {},
                         np.ones((64, 96), bool), {"total_s": 1.0}, rig=str(RIG_FILE))
    return write_report(result, folder)


def test_plan_from_a_study_that_chose_btf_a_is_the_btf_a_plan(tmp_path, capsys):
    report = a_report(tmp_path / "study", "BTF-A")
    assert main(["plan", "--from-study", str(report), "--rig", str(RIG_FILE), "--out", str(tmp_path / "p.yaml"),
                 "--json"]) == 0
    plan = load_plan(tmp_path / "p.yaml")
    direct = build_plan(load_rig(RIG_FILE), "btf-a")
    assert plan.scheme == "btf-a" and plan.processing is None
    assert [c.steps for c in plan.captures] == [c.steps for c in direct.captures]
    assert "sampling study" in plan.scheme_note
    assert "processing" not in json.loads((tmp_path / "p.yaml").read_text())


def test_plan_from_a_study_that_chose_btf_r_asks_processing_for_half_the_texture(tmp_path, capsys):
    report = a_report(tmp_path / "study", "BTF-R")
    assert main(["plan", "--from-study", str(report), "--rig", str(RIG_FILE), "--out", str(tmp_path / "p.yaml")]) == 0
    assert "tiles 128²" in capsys.readouterr().out
    plan = load_plan(tmp_path / "p.yaml")  # its hash covers the processing settings
    assert (plan.scheme, len(plan.captures)) == ("btf-r", 484)
    assert (plan.processing.size, plan.processing.tile_size) == (512, 128)
    assert texture_sizes(plan, None, None) == (512, 128)
    assert texture_sizes(plan, 1024, None) == (1024, 128)  # what the technician types wins


def test_a_plan_without_processing_settings_keeps_its_file_and_hash(tmp_path):
    plan = build_plan(load_rig(RIG_FILE), "filipA:filipA")
    before = plan.plan_sha256
    save_plan(plan, tmp_path / "p.yaml")
    assert "processing" not in (tmp_path / "p.yaml").read_text()
    assert load_plan(tmp_path / "p.yaml").plan_sha256 == before
    assert texture_sizes(plan, None, None) == (1024, 256)


@pytest.mark.parametrize("make, reason", [
    (lambda p: p.mkdir(), "no report.json"),
    (lambda p: (p.mkdir(), (p / "report.json").write_text('{"format": "other"}')), "not a btfrig-study/1 report"),
    (lambda p: (p.mkdir(), (p / "report.json").write_text("{")), "cannot be read"),
])
def test_a_folder_that_is_no_study_report_is_one_line_and_writes_no_plan(tmp_path, capsys, make, reason):
    make(tmp_path / "study")
    assert main(["plan", "--from-study", str(tmp_path / "study"), "--out", str(tmp_path / "p.yaml")]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("btfrig plan: error: ") and reason in err
    assert not (tmp_path / "p.yaml").exists()


def test_processing_makes_the_texture_size_the_plan_asks(tmp_path):
    from btfrig.processing.pipeline import process_dataset
    from btfrig.processing.store import STORE_NAME
    import zarr

    report = a_report(tmp_path / "study", "BTF-R")
    assert main(["plan", "--from-study", str(report), "--rig", str(RIG_FILE), "--out", str(tmp_path / "p.yaml")]) == 0
    cal = make_calibration(tmp_path / "cal", downscale=8, charuco_views=6)
    ds = make_dataset(tmp_path / "ds", tmp_path / "p.yaml", captures=[0], downscale=8)
    process_dataset(ds.root, cal, workers=1)
    store = zarr.open_group(str(ds.root / STORE_NAME), mode="r")
    assert store["textures"].shape[1:] == (512, 512, 3) and store["tiles"].shape[1:] == (128, 128, 3)
    assert store["processed"][0] == 1
