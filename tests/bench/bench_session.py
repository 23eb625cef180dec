"""Session benchmark: the azari22 x azari22 session (484 captures) on the twin.

Figures (the "session" section of docs/benchmarks.md):

- Simulated time from the first capture's shutter to the last, against the plan's own
  time model over the same span: the move times (settle included) of captures 2..484
  plus one exposure each. Target <= 1.03. The shutter times are the frames' capture
  times (the synthetic camera stamps each DNG with the simulated time of its exposure).
  Measured twice in the same run: at the default options a user runs (the twin's idle
  clock following the host, the camera at its default size), and with the idle clock
  stopped (`--speed 0`) and the camera downscaled, where simulated time is only what the
  rig's commands take. The simulator bills the rig for none of its own work (rendering,
  bookkeeping; docs/simulator.md, "Whose time"), so the two agree within 0.5 % unless the
  host's own latency is that large.
- The runner's own host overhead per shot: the engine's wall time less its waits on
  the board's replies and on frames, over the shots: the time the rig stands idle
  because of the host (the journal's fsyncs, the step checks, matching, the manifest).
  Target < 20 ms. Frame checks (decode and SHA-256) run in the ingest thread beside the
  capture loop, so they count only where they hold it up. The CPU time of the runner's
  process per shot (every thread, frame checks included) is reported beside it; unlike
  the wall figure it hardly grows with other jobs on the machine.

Rerun: `.venv/bin/python -m pytest -q tests/bench/bench_session.py -s` (some ten minutes:
the camera renders 488 frames twice, once at its default size).
"""

from __future__ import annotations

import datetime as dt
import json
import os
import subprocess
from pathlib import Path

import yaml

from btfrig.planning.plan_file import load_plan
from btfrig.rig import load_rig
from tests.bench.report import write_section
from tests.sessionrun import btfrig


def run_session(plan_file: Path, dataset: Path, *sim_options: str) -> tuple[float, dict, int, int]:
    """(first-to-last shutter span in simulated seconds, the run's timing, shots, captures stored)."""
    done = subprocess.run(btfrig("session", "run", "--plan", plan_file, "--device", "sim", "--out", dataset,
                                 "--darks", "1", "--no-progress", "--frame-timeout", "300",
                                 *(f"--sim-option={o}" for o in sim_options)),
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-2000:]
    caps = yaml.safe_load((dataset / "dataset.yaml").read_text())["captures"]
    assert all(c["status"] == "stored" for c in caps)
    times = [dt.datetime.fromisoformat(c["capture_time"]) for c in caps]
    stop = [json.loads(line) for line in (dataset / "journal.jsonl").read_text().splitlines()][-1]
    return (times[-1] - times[0]).total_seconds(), stop["timing"], stop["shots_this_run"], len(caps)


def test_azari22_session_time_and_host_overhead(rig_path: Path, tmp_path: Path) -> None:
    plan_file = tmp_path / "plan.yaml"
    subprocess.run(btfrig("plan", "--scheme", "azari22:azari22", "--rig", rig_path, "--out", plan_file),
                   check=True, capture_output=True)
    plan = load_plan(plan_file)
    rig = load_rig(rig_path)
    model = sum(c.move_time_s for c in plan.captures[1:]) + (len(plan.captures) - 1) * rig.camera.exposure_s
    measured, timing, shots, stored = run_session(plan_file, tmp_path / "stopped", "--speed=0", "--camera-downscale=8")
    assert stored == 484
    default_span, default_timing, default_shots, _ = run_session(plan_file, tmp_path / "default")
    ratio, default_ratio = measured / model, default_span / model
    agreement = default_ratio / ratio - 1
    cpu_ms = timing["cpu_s"] / shots * 1000
    overhead_ms = (timing["run_s"] - timing["link_s"] - timing["frame_wait_s"]) / shots * 1000
    link_ms = timing["link_s"] / shots * 1000
    default_overhead_ms = (default_timing["run_s"] - default_timing["link_s"] - default_timing["frame_wait_s"]) \
        / default_shots * 1000
    load = os.getloadavg()[0]
    write_section("session", f"""## Session runner (tests/bench/bench_session.py)

azari22 x azari22, {stored} captures + 2 darks, default rig, `btfrig session run --device sim` on the twin:

| figure | value | target |
|---|---|---|
| first to last shutter, simulated, idle clock stopped, camera downscaled 8 | {measured:.1f} s ({measured / 60:.1f} min) | |
| plan model over that span (moves with settle + one exposure each) | {model:.1f} s | |
| ratio, idle clock stopped | {ratio:.4f} | <= 1.03 |
| ratio at the default options (idle clock on, camera at its default size) | {default_ratio:.4f} | |
| the two ratios' difference (default / stopped - 1) | {agreement * 100:+.2f} % | within ±0.5 % |
| runner's host overhead per shot (wall, waits on the board and on frames excluded) | {overhead_ms:.1f} ms | < 20 ms |
| the same at the default options | {default_overhead_ms:.1f} ms | |
| runner's CPU time per shot (every thread, frame checks included) | {cpu_ms:.1f} ms | |
| serial round trips to the twin per shot | {link_ms:.1f} ms | |
| whole run, wall, downscaled camera / default camera (the rendering dominates) | {timing['run_s']:.0f} s / {default_timing['run_s']:.0f} s | |

Load average (1 min) at the end of the run: {load:.1f} on 2 cores.

Rerun: `.venv/bin/python -m pytest -q tests/bench/bench_session.py -s`.""")
    print(f"session bench: {measured:.1f} s vs model {model:.1f} s (ratio {ratio:.4f}; at the default options "
          f"{default_ratio:.4f}, {agreement * 100:+.2f} %); host overhead {overhead_ms:.1f} ms/shot, CPU "
          f"{cpu_ms:.1f} ms/shot, load {load:.1f}")
    assert ratio <= 1.03
    assert overhead_ms < 20.0
