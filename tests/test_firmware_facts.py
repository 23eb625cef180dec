"""One source for the firmware's fixed facts (firmware/facts.yaml): every copy is generated
from it, and the drift check fails when a copy changes on one side only."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

GENERATOR = Path("firmware") / "tools" / "gen_facts.py"
# What the drift check reads: the facts file, the generated copies and the sources scanned
# for hand-written copies.
TREE = ("firmware/facts.yaml", "firmware/src", "simulator/btfrig_sim", "simulator/simavr/src", "host/btfrig")


def _run(repo: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(repo / GENERATOR), *args], cwd=repo, capture_output=True, text=True)


@pytest.fixture
def tree(repo: Path, tmp_path: Path) -> Path:
    """A copy of the parts of the repository the drift check reads."""
    root = tmp_path / "tree"
    for rel in TREE:
        src, dst = repo / rel, root / rel
        dst.parent.mkdir(parents=True, exist_ok=True)
        if src.is_dir():
            shutil.copytree(src, dst, ignore=shutil.ignore_patterns("__pycache__", "build"))
        else:
            shutil.copy2(src, dst)
    return root


def _replace(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text, f"{path}: {old!r} not found"
    path.write_text(text.replace(old, new, 1))


def test_committed_copies_match_the_facts(repo: Path) -> None:
    result = _run(repo, "--check")
    assert result.returncode == 0, result.stderr


def test_the_unchanged_tree_copy_passes(repo: Path, tree: Path) -> None:
    result = _run(repo, "--check", "--repo", str(tree))
    assert result.returncode == 0, result.stderr


@pytest.mark.parametrize(("copy", "old", "new"), [
    ("firmware/src/core/facts.h", "kMinStepRate = 100.0f", "kMinStepRate = 50.0f"),
    ("firmware/src/hw/pins.h", "#define A_MIN_BIT  3", "#define A_MIN_BIT  4"),
    ("simulator/simavr/src/firmware_facts.h", "#define FIRMWARE_IR_FRAMES 2", "#define FIRMWARE_IR_FRAMES 3"),
    ("host/btfrig/firmware_facts.py", "HOMING_BACK_OFF_DEG = 2", "HOMING_BACK_OFF_DEG = 3"),
])
def test_a_generated_copy_changed_on_one_side_fails(repo: Path, tree: Path, copy: str, old: str, new: str) -> None:
    _replace(tree / copy, old, new)
    result = _run(repo, "--check", "--repo", str(tree))
    assert result.returncode == 1
    assert f"{copy} is out of date with firmware/facts.yaml" in result.stderr
    assert result.stderr.count("out of date") == 1, result.stderr


def test_the_facts_changed_alone_fails_for_every_copy(repo: Path, tree: Path) -> None:
    _replace(tree / "firmware" / "facts.yaml", "min_step_rate: 100", "min_step_rate: 120")
    result = _run(repo, "--check", "--repo", str(tree))
    assert result.returncode == 1
    for copy in ("firmware/src/core/facts.h", "host/btfrig/firmware_facts.py"):
        assert f"{copy} is out of date" in result.stderr
    # Regenerating brings every side along.
    assert _run(repo, "--repo", str(tree)).returncode == 0
    assert "kMinStepRate = 120.0f;" in (tree / "firmware" / "src" / "core" / "facts.h").read_text()
    assert "MIN_STEP_RATE = 120.0" in (tree / "host" / "btfrig" / "firmware_facts.py").read_text()
    assert _run(repo, "--check", "--repo", str(tree)).returncode == 0


@pytest.mark.parametrize(("copy", "line", "what"), [
    ("simulator/btfrig_sim/twin/config.py", "ML_L3 = (2000, 27830, 390, 1580)\n", "the ML-L3 table"),
    ("simulator/simavr/src/irdecode.c", 'static const char *table = "2000,27830,390";\n', "the ML-L3 table"),
    ("simulator/btfrig_sim/twin/machine.py", "STOPPED_OK = {105, 110, 114, 115, 119}\n",
     "the commands allowed when stopped"),
    ("simulator/btfrig_sim/rigmodel.py", 'X_PINS = ("F0", "F1", "D7")\n', "socket X's pins"),
])
def test_a_hand_written_copy_is_found(repo: Path, tree: Path, copy: str, line: str, what: str) -> None:
    path = tree / copy
    lineno = len(path.read_text().splitlines()) + 1
    path.write_text(path.read_text() + line)
    result = _run(repo, "--check", "--repo", str(tree))
    assert result.returncode == 1
    assert f"{copy}:{lineno}: a hand-written copy of {what}" in result.stderr


def test_a_pin_moved_in_the_facts_moves_in_the_firmware_and_the_figure(repo: Path, tree: Path) -> None:
    _replace(tree / "firmware" / "facts.yaml", "en: D24 PA2", "en: D23 PA1")
    assert _run(repo, "--repo", str(tree)).returncode == 0
    assert "#define A_EN_BIT  1" in (tree / "firmware" / "src" / "hw" / "pins.h").read_text()
    tool = _load_tool(repo, "draw_wiring")
    out = tree / "wiring.svg"
    tool.draw(tool.read_pin_map(tree / "firmware" / "facts.yaml"), out)
    svg = out.read_text()
    assert "EN D23 PA1" in svg and "EN D24 PA2" not in svg


def test_a_malformed_pin_is_named(repo: Path, tree: Path) -> None:
    _replace(tree / "firmware" / "facts.yaml", "step: D46 PL3", "step: PL3")
    result = _run(repo, "--repo", str(tree))
    assert result.returncode == 1
    assert "pins.sockets.Z.step" in result.stderr and "'PL3'" in result.stderr


def _load_tool(repo: Path, name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"btfrig_{name}", repo / "firmware" / "tools" / f"{name}.py")
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)  # type: ignore[union-attr]
    return tool


def test_the_wiring_figure_is_drawn_from_the_pin_map_atomically(repo: Path, tmp_path: Path) -> None:
    tool = _load_tool(repo, "draw_wiring")
    out = tmp_path / "wiring.svg"
    tool.draw(tool.read_pin_map(tool.FACTS), out)
    svg = out.read_text()
    assert svg.lstrip().startswith("<?xml") and "D54 PF0" in svg and "D6 PH3 OC4A" in svg
    assert sorted(p.name for p in tmp_path.iterdir()) == ["wiring.svg"]
    # clip paths named in order, not by a memory address (which differs from process to process)
    assert 'clip-path="url(#clip0)"' in svg and not re.search(r'id="p[0-9a-f]{10}"', svg)
    assert svg == (repo / "docs" / "wiring.svg").read_text(), "docs/wiring.svg is stale: rerun draw_wiring.py"
