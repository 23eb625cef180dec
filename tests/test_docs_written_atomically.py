"""The scripts that regenerate files under docs/ replace them atomically (issue 17).

A file written in place keeps its inode (the writer truncates and rewrites it, and a
reader can see half of it); one replaced through btfrig.atomic_file is a new inode
renamed over the old. Each writer is run on a target in a temporary folder that
already holds an old version, and the target must be a new, complete file.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PNG = b"\x89PNG\r\n\x1a\n"


def _script(name: str):
    path = REPO / "docs" / "figures" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"docs_figures_{name}", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _old_version(path: Path) -> int:
    path.write_bytes(b"old figure")
    return path.stat().st_ino


def test_the_kinematics_figure_is_replaced_not_rewritten(tmp_path, monkeypatch):
    script = _script("make_kinematics_figure")
    out = tmp_path / "kinematics.png"
    old = _old_version(out)
    monkeypatch.setattr(script, "OUT", out)
    script.main()
    assert out.stat().st_ino != old and out.read_bytes().startswith(PNG)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["kinematics.png"]  # no temporary left behind


def test_the_ssim_figures_are_replaced_not_rewritten(tmp_path, monkeypatch):
    script = _script("make_iqm_ssim_figures")
    names = ("iqm-ssim-cw-ssim.png", "iqm-compare-ssim.png")
    old = {n: _old_version(tmp_path / n) for n in names}
    monkeypatch.setattr(script, "HERE", tmp_path)
    script.main()
    for n in names:
        assert (tmp_path / n).stat().st_ino != old[n] and (tmp_path / n).read_bytes().startswith(PNG), n


@pytest.mark.parametrize("twice", [False, True])
def test_a_benchmark_section_replaces_the_page(tmp_path, twice):
    from tests.bench.report import write_section

    page = tmp_path / "benchmarks.md"
    old = _old_version(page)
    write_section("processing", "figures", path=page)
    if twice:
        old = page.stat().st_ino
        write_section("processing", "figures again", path=page)
    assert page.stat().st_ino != old and "<!-- BEGIN processing -->" in page.read_text()
