"""The host package's dependency rules (docs/architecture.md, "Dependency rules").

An AST walk over every module of host/btfrig: each import (at the top or inside a
function, absolute or relative, or a constant `importlib.import_module("...")`) is
resolved to a dotted module name and checked against the rules below. The checker is
run on the real tree and on a small temporary tree that breaks every rule, so a rule
that stopped catching anything would fail here too.
"""

from __future__ import annotations

import ast
import textwrap
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path

HOST_PACKAGE = Path(__file__).resolve().parents[1] / "host" / "btfrig"

# The top of the package: shared by everyone, importing no sub-package.
CORE = ("btfrig.rig", "btfrig.config_yaml", "btfrig.errors", "btfrig.atomic_file", "btfrig.firmware_facts")


@dataclass(frozen=True)
class Rule:
    """Modules under any of `sources` may not import modules under any of `forbidden`,
    unless the target is under one of `allowed` or the importer under one of `exempt`."""

    name: str
    sources: tuple[str, ...]
    forbidden: tuple[str, ...]
    allowed: tuple[str, ...] = ()
    exempt: tuple[str, ...] = ()


RULES = (
    Rule("the host package never imports the simulator (`btfrig sim` is an entry point)",
         ("btfrig",), ("btfrig_sim",)),
    Rule("nothing imports the daemon (it sits on top; only its own CLI command starts it)",
         ("btfrig",), ("btfrig.daemon",), exempt=("btfrig.daemon", "btfrig.commands.serve")),
    Rule("processing never imports the link (it works on datasets, never on the rig)",
         ("btfrig.processing",), ("btfrig.link",)),
    Rule("planning is pure computation: it imports only the core and itself",
         ("btfrig.planning",), ("btfrig",), allowed=("btfrig.planning", *CORE)),
    Rule("the link imports only the core, planning and itself (never a session, processing or a command)",
         ("btfrig.link",), ("btfrig",), allowed=("btfrig.link", "btfrig.planning", *CORE)),
    Rule("iqm knows nothing of the rig: it imports only itself, errors and atomic_file",
         ("btfrig.iqm",), ("btfrig",), allowed=("btfrig.iqm", "btfrig.errors", "btfrig.atomic_file")),
    Rule("the core modules import no sub-package",
         CORE, ("btfrig",), allowed=CORE),
    Rule("sessions never import the daemon or a CLI command",
         ("btfrig.session",), ("btfrig.daemon", "btfrig.commands")),
    Rule("the renderer imports only the core, iqm (the display model) and itself; it reads a dataset by its layout",
         ("btfrig.render",), ("btfrig",), allowed=("btfrig.render", "btfrig.iqm", *CORE)),
    Rule("the study judges a dataset on disk: it imports only the core, planning, render, iqm and itself",
         ("btfrig.study",), ("btfrig",), allowed=("btfrig.study", "btfrig.planning", "btfrig.render", "btfrig.iqm", *CORE)),
)


def _under(name: str, prefix: str) -> bool:
    return name == prefix or name.startswith(prefix + ".")


def module_name(path: Path, package_dir: Path) -> str:
    rel = path.relative_to(package_dir.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, package_dir: Path) -> list[tuple[str, int]]:
    """Every module `path` imports, as (dotted name, line). `from a import b` yields
    both `a` and `a.b`, since b may be a module."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = module_name(path, package_dir)
    is_package = path.name == "__init__.py"
    found: list[tuple[str, int]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(alias.name, node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base if is_package else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                stem = ".".join(base + ([node.module] if node.module else []))
            else:
                stem = node.module or ""
            found.append((stem, node.lineno))
            found += [(f"{stem}.{alias.name}", node.lineno) for alias in node.names if alias.name != "*"]
        elif (isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant)
              and isinstance(node.args[0].value, str)
              and getattr(node.func, "attr", getattr(node.func, "id", None)) in ("import_module", "__import__")):
            found.append((node.args[0].value, node.lineno))
    return found


def violations(package_dir: Path, rules: tuple[Rule, ...] = RULES) -> list[str]:
    """One line per broken rule: `file:line: module imports target (rule)`."""
    out = []
    for path in sorted(package_dir.rglob("*.py")):
        here = module_name(path, package_dir)
        for target, line in imports_of(path, package_dir):
            if target == package_dir.name:
                continue  # `from btfrig import x`: the root __init__ is empty; x is checked on its own
            for rule in rules:
                if not any(_under(here, s) for s in rule.sources) or any(_under(here, e) for e in rule.exempt):
                    continue
                if any(_under(target, a) for a in rule.allowed):
                    continue
                if any(_under(target, f) for f in rule.forbidden):
                    rel = path.relative_to(package_dir.parent)
                    out.append(f"{rel}:{line}: {here} imports {target} (rule: {rule.name})")
    return out


def test_the_host_package_keeps_every_rule():
    assert violations(HOST_PACKAGE) == []


def test_the_walk_sees_the_real_imports():
    """Guards against a checker that passes because it reads nothing."""
    planner = HOST_PACKAGE / "planning" / "planner.py"
    names = {name for name, _ in imports_of(planner, HOST_PACKAGE)}
    assert {"btfrig.planning.kinematics", "btfrig.planning.plan_file", "btfrig.rig"} <= names
    gcode = {name for name, _ in imports_of(HOST_PACKAGE / "link" / "plan_gcode.py", HOST_PACKAGE)}
    assert "btfrig.planning.plan_file" in gcode


def _write(root: Path, rel: str, text: str = "") -> None:
    path = root / rel
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))


def test_every_rule_catches_a_violation(tmp_path):
    pkg = tmp_path / "btfrig"
    for rel in ("__init__.py", "planning/__init__.py", "link/__init__.py", "iqm/__init__.py",
                "processing/__init__.py", "session/__init__.py", "daemon/__init__.py", "commands/__init__.py",
                "render/__init__.py"):
        _write(pkg, rel)
    _write(pkg, "render/btf.py", "from btfrig.iqm.display import Display\nfrom btfrig.processing import store\n")
    _write(pkg, "commands/sim.py", "def run():\n    from btfrig_sim.serve import serve\n")
    _write(pkg, "session/runner.py", "from ..daemon import app\n")
    _write(pkg, "processing/decode.py", "import btfrig.link.riglink\n")
    _write(pkg, "planning/planner.py", "from btfrig.rig import Rig\nfrom btfrig.link import plan_gcode\n")
    _write(pkg, "link/riglink.py", "from btfrig.session import journal\n")
    _write(pkg, "iqm/vdp.py", "import importlib\nrig = importlib.import_module('btfrig.rig')\n")
    _write(pkg, "rig.py", "from btfrig.planning import kinematics\n")
    _write(pkg, "study/runner.py", "from btfrig.render import render\nfrom btfrig.session import dataset\n")
    # Allowed, so not reported: the daemon's own CLI command, the link using planning.
    _write(pkg, "commands/serve.py", "from btfrig.daemon import app\n")
    _write(pkg, "link/plan_gcode.py", "from btfrig.planning.plan_file import Plan\n")

    found = violations(pkg)
    text = "\n".join(found)
    assert "btfrig/commands/sim.py:2: btfrig.commands.sim imports btfrig_sim.serve" in text
    assert "btfrig/session/runner.py:1: btfrig.session.runner imports btfrig.daemon (rule: nothing imports" in text
    assert "btfrig/processing/decode.py:1: btfrig.processing.decode imports btfrig.link.riglink" in text
    assert "btfrig/planning/planner.py:2: btfrig.planning.planner imports btfrig.link" in text
    assert "planner.py:1" not in text  # planning may use the rig description
    assert "btfrig/link/riglink.py:1: btfrig.link.riglink imports btfrig.session" in text
    assert "btfrig/iqm/vdp.py:2: btfrig.iqm.vdp imports btfrig.rig" in text
    assert "btfrig/rig.py:1: btfrig.rig imports btfrig.planning" in text
    assert "btfrig/render/btf.py:2: btfrig.render.btf imports btfrig.processing" in text
    assert "render/btf.py:1" not in text  # the renderer may use iqm's display model
    assert "commands/serve.py" not in text and "plan_gcode.py" not in text
    assert "btfrig/study/runner.py:2: btfrig.study.runner imports btfrig.session (rule: the study" in text
    assert "study/runner.py:1" not in text  # the study renders
    assert all(line.count("(rule: ") == 1 for line in found)


def test_the_simulator_registers_its_command_through_an_entry_point():
    found = {ep.name: ep.value for ep in entry_points(group="btfrig.commands")}
    assert found.get("sim") == "btfrig_sim.command:register", (
        "the `btfrig sim` entry point is missing: reinstall (make setup, or pip install -e '.[dev]')")


def import_circles(package_dir: Path, within: str) -> list[list[str]]:
    """The circles of imports among the modules under `within` (each at least two
    modules that import one another, directly or round about), function-level imports
    included."""
    modules = {module_name(p, package_dir): p for p in package_dir.rglob("*.py")}
    modules = {m: p for m, p in modules.items() if _under(m, within)}
    graph = {m: sorted({t for t, _ in imports_of(p, package_dir) if t in modules and t != m})
             for m, p in modules.items()}
    circles, done = [], set()
    for start in sorted(graph):  # the modules `start` reaches that reach it back: its circle
        if start in done or start not in _reachable(graph, start):
            continue
        circle = sorted(m for m in _reachable(graph, start) if start in _reachable(graph, m))
        done.update(circle)
        circles.append(circle)
    return circles


def _reachable(graph: dict[str, list[str]], start: str) -> set[str]:
    reach, todo = set(), [start]
    while todo:
        for nxt in graph[todo.pop()]:
            if nxt not in reach:
                reach.add(nxt)
                todo.append(nxt)
    return reach


def test_the_daemons_modules_import_one_another_in_no_circle(tmp_path):
    assert import_circles(HOST_PACKAGE, "btfrig.daemon") == []
    pkg = tmp_path / "btfrig"
    _write(pkg, "__init__.py")
    _write(pkg, "daemon/__init__.py")
    _write(pkg, "daemon/service.py", "from .calibrations import Calibrations\n")
    _write(pkg, "daemon/calibrations.py", "def start():\n    from .service import Conflict\n")
    _write(pkg, "daemon/errors.py", "")
    assert import_circles(pkg, "btfrig.daemon") == [["btfrig.daemon.calibrations", "btfrig.daemon.service"]]
