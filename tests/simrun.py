"""Helpers the simulator tests share: a quick rig file, and running G-code through RigLink."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import yaml

from btfrig.link.riglink import RigLink
from btfrig.planning.plan_file import Plan, load_plan
from btfrig.rig import Rig, load_rig


def quick_rig(rig_path: Path, out_dir: Path, *, speed_factor: float = 4.0, accel_factor: float = 16.0,
              settle_s: float = 0.05, exposure_s: float | None = None, write_s: float | None = 0.2) -> Path:
    """The default rig with faster joints, a short settle, a fast card (`write_s`, so the
    camera's buffer never paces the quicker captures; None keeps the rig's 1.5 s) and, if
    given, another exposure, so firmware-in-the-loop runs cover a whole plan in little
    simulated time. Everything else (gears, limits, switches) stays as it is, so the step
    targets are those of the real rig."""
    data = yaml.safe_load(rig_path.read_text())
    data["name"] = data["name"] + "-quick"
    for joint in data["joints"].values():
        joint["max_speed_deg_s"] = joint["max_speed_deg_s"] * speed_factor
        joint["max_accel_deg_s2"] = joint["max_accel_deg_s2"] * accel_factor
    data["timing"]["settle_s"] = settle_s
    if exposure_s is not None:
        data["camera"]["exposure_s"] = exposure_s
    if write_s is not None:
        data["camera"]["write_s"] = write_s
    out = out_dir / "quick-rig.yaml"
    out.write_text(yaml.safe_dump(data, sort_keys=False))
    return out


def run_lines(link: RigLink, lines: list[str]) -> list[str]:
    """Sends every line; returns the firmware's error lines (there should be none)."""
    errors = []
    for line in lines:
        reply = link.send(line, timeout_s=60.0)
        errors += [f"{line}: {e}" for e in reply.errors]
    return errors


def quick_filipA_plan(rig_path: Path, out_dir: Path, **quick: float | None) -> tuple[Rig, Plan]:
    """The quick rig (`quick` goes to quick_rig) and its filipA x filipA plan (121
    captures), made by `btfrig plan`."""
    rig_file = quick_rig(rig_path, out_dir, **quick)
    plan_file = out_dir / "plan.yaml"
    done = subprocess.run([sys.executable, "-m", "btfrig.cli", "plan", "--scheme", "filipA:filipA",
                           "--rig", str(rig_file), "--out", str(plan_file), "--json"],
                          capture_output=True, text=True, check=True)
    assert json.loads(done.stdout)["captures"] == 121
    return load_rig(rig_file), load_plan(plan_file)

