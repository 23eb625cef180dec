"""The simulator does not bill the rig for its own work: a session at the default options
(the twin's idle clock following the wall clock) spans, in the frames' own simulated
shutter times, what the plan's time model says, even when the synthetic camera renders
each frame more slowly than the rig shoots them (docs/simulator.md, "Whose time")."""

from __future__ import annotations

import datetime as dt
import subprocess
from pathlib import Path

import yaml

from btfrig.planning.plan_file import load_plan
from btfrig.rig import load_rig
from tests.sessionrun import btfrig, small_scheme

SLOWDOWN_S = 3.0  # per frame: longer than a capture cycle, so frames pile up behind the render
HOST_ALLOWANCE_S = 0.25  # the host's own latency per capture that may count, on a loaded machine


def test_a_slow_render_does_not_stretch_the_rigs_time(rig_path: Path, tmp_path: Path) -> None:
    data = yaml.safe_load(rig_path.read_text())
    data["camera"]["buffer_frames"] = 2  # the host waits for frames as soon as two are owed
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text(yaml.safe_dump(data, sort_keys=False))
    scheme = small_scheme(tmp_path, rings=((35.0, 3),))
    plan_file = tmp_path / "plan.yaml"
    subprocess.run(btfrig("plan", "--scheme", f"{scheme}:{scheme}", "--rig", rig_file, "--out", plan_file),
                   check=True, capture_output=True)
    plan, rig = load_plan(plan_file), load_rig(rig_file)
    dataset = tmp_path / "dataset"
    run = subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", "sim", "--out", dataset,
                                "--darks", "1", "--no-progress", "--frame-timeout", "300",
                                f"--sim-option=--camera-slowdown={SLOWDOWN_S}"),
                         capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stderr[-3000:]
    caps = yaml.safe_load((dataset / "dataset.yaml").read_text())["captures"]
    assert len(caps) == len(plan.captures) >= 6 and all(c["status"] == "stored" for c in caps)
    times = [dt.datetime.fromisoformat(c["capture_time"]) for c in caps]
    span = (times[-1] - times[0]).total_seconds()
    model = sum(c.move_time_s for c in plan.captures[1:]) + (len(plan.captures) - 1) * rig.camera.exposure_s
    # Billed the render, each capture would come SLOWDOWN_S less a cycle later than the last.
    assert model * 0.99 <= span <= model * 1.03 + HOST_ALLOWANCE_S * (len(caps) - 1), (span, model)
