"""Cycle-accurate measurements of the firmware under simavr, and the twin's speed.

- the step interrupt's cost in cycles (TIMER1_COMPA, entry to RETI, counted by the harness);
- the highest coordinated 4-axis step rate with no missed or extra steps and every STEP
  phase at least 1 us long (the A4988's minimum);
- the IR shutter waveform's timing error against the ML-L3 table;
- the twin's speed on a full 6561-capture session, against simulated session time, and
  against simavr on the same 121-capture plan.

Run: `make bench` or `.venv/bin/python -m pytest -q tests/bench/bench_simavr.py -s`.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest

from btfrig.link.plan_gcode import session_gcode
from btfrig.planning.planner import build_plan
from btfrig.link.riglink import RigLink
from btfrig.rig import load_rig
from btfrig_sim.rigmodel import ML_L3_US, power_up_steps, rig_model
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin import FirmwareTwin
from btfrig_sim.twin.transport import TwinPort
from tests.bench.report import write_section
from tests.simrun import quick_rig, run_lines

F_CPU = 16_000_000
STEPS_PER_DEG = 1000  # M92 for the rate runs: fine steps, so rates are set by M203 alone
MOVE_DEG = 5
FAR = "100000000"  # switches out of the way for the rate runs
NO_SWITCHES = {f"axis.{a}.{side}_steps": (f"-{FAR}" if side == "min" else FAR)
               for a in "XYA" for side in ("min", "max")}


def rate_run(firmware: Path, rate_per_axis: int, *, profile: bool = False) -> dict:
    """One coordinated move of all four axes at `rate_per_axis` steps/s each."""
    with SimavrRig(firmware, settings=NO_SWITCHES, profile_step_isr=profile) as sim:
        with RigLink(sim.path) as link:
            speed = rate_per_axis / STEPS_PER_DEG
            for line in (f"M92 X{STEPS_PER_DEG} Y{STEPS_PER_DEG} Z{STEPS_PER_DEG} A{STEPS_PER_DEG}",
                         "M211 S0", f"M203 X{speed} Y{speed} Z{speed} A{speed}",
                         "M201 X2000 Y2000 Z2000 A2000",
                         f"G1 X{MOVE_DEG} Y{MOVE_DEG} Z{MOVE_DEG} A{MOVE_DEG} F{speed * 60 * 2:.3f}"):
                link.send(line, check=True)
            t0 = sim.sim_time()
            link.send("M400", check=True)
            t1 = sim.sim_time()
            counts = link.counts()
        status = sim.status()
        start = power_up_steps(sim.model)
    want = MOVE_DEG * STEPS_PER_DEG
    axes = status["axes"]
    moved = {a: status["steps"][a] - start[a] for a in "XYZA"}
    clean = (all(v == want for v in counts.values()) and all(axes[a]["seen"] == want for a in "XYZA")
             and all(moved[a] == want for a in "XYZA") and all(axes[a]["short_pulses"] == 0 for a in "XYZA"))
    return {"rate": rate_per_axis, "clean": clean, "counts": counts, "seen": {a: axes[a]["seen"] for a in "XYZA"},
            "move_s": t1 - t0,
            "isr": status.get("isr"), "cycles": status["cycle"]}


@pytest.mark.bench
@pytest.mark.firmware
def test_bench_simavr(firmware_elf: Path, rig_path: Path, tmp_path: Path) -> None:
    sections = ["## simavr: the firmware measured cycle by cycle", ""]

    # 1. Step ISR cost, on a 4-axis move at 10 000 steps/s per axis.
    prof = rate_run(firmware_elf, 10_000, profile=True)
    isr = prof["isr"]
    assert isr and prof["clean"]
    ticks_per_s = 40_000
    sections += [
        "### Step interrupt (TIMER1_COMPA), cycles from the vector to RETI, 4 axes at 10 000 steps/s each",
        "",
        "The firmware ticks at 8x the block's nominal step rate, clamped to 4..40 kHz (40 kHz here).",
        "",
        "| min | mean | max | calls | CPU share at 40 kHz (mean) | at 40 kHz (max) |",
        "|---:|---:|---:|---:|---:|---:|",
        f"| {isr['min']} | {isr['mean']:.1f} | {isr['max']} | {isr['count']} | "
        f"{isr['mean'] * ticks_per_s / F_CPU:.1%} | {isr['max'] * ticks_per_s / F_CPU:.1%} |",
        "",
        "min is a tick with no step; max a tick that steps all four axes (or starts a block). "
        "The core's 5-cycle interrupt response comes on top.",
        "",
    ]

    # 2. Highest clean coordinated 4-axis rate.
    rows = ["| asked, steps/s per axis | clean | achieved mean, per axis | achieved, 4 axes total | move time (sim s) |",
            "|---:|:---:|---:|---:|---:|"]
    best = 0
    for rate in (5_000, 10_000, 20_000, 30_000, 40_000, 50_000):
        r = rate_run(firmware_elf, rate)
        achieved = MOVE_DEG * STEPS_PER_DEG / r["move_s"]  # ramps included (2000 deg/s^2: ~20 ms)
        rows.append(f"| {rate} | {'yes' if r['clean'] else 'NO'} | {achieved:.0f} | {4 * achieved:.0f} | {r['move_s']:.3f} |")
        if r["clean"]:
            best = max(best, achieved)
    sections += ["### Coordinated 4-axis step rate (5 degrees on every axis at 1000 steps/degree)", "", *rows, "",
                 f"Highest clean rate: **{best:.0f} steps/s per axis = {4 * best:.0f} steps/s total** "
                 f"(target: 40 000 total), measured as steps over the move's simulated time. 'Clean': the "
                 "firmware's counts, the rising edges the drivers saw and the motor positions all equal the "
                 "5000 steps asked, and no STEP phase was shorter than 1 us. Above ~20k steps/s per axis the "
                 "4-axis step interrupt outlasts its tick, so the move runs slower than asked, but no step is lost.",
                 ""]
    assert 4 * best >= 40_000

    # 3. IR shutter waveform against the ML-L3 table.
    with SimavrRig(firmware_elf) as sim:
        with RigLink(sim.path) as link:
            for _ in range(5):
                link.send("M240", check=True)
        sim.log.wait_for(lambda e: e["ev"] == "ir_frame" and e["count"] == 5)
        frames = sim.log.of("shutter") + sim.log.of("ir_frame")
    errors = [[f["errors_us"][i] for f in frames] for i in range(len(ML_L3_US))]
    carriers = [f["carrier_hz"] for f in frames]
    gaps = []
    shots, repeats = sim.log.of("shutter"), sim.log.of("ir_frame")
    for s, r in zip(shots, repeats):
        gaps.append((r["t"] - s["t"]) * 1e6 - sum(f for f in r["durations_us"]))
    sections += ["### IR shutter (ML-L3), decoded from the OC4A pin: error against the table (us)", "",
                 "| entry | table | mean error | worst error |", "|---|---:|---:|---:|"]
    for i, table in enumerate(ML_L3_US):
        kind = "mark" if i % 2 == 0 else "space"
        sections.append(f"| {i} ({kind}) | {table} | {sum(errors[i]) / len(errors[i]):+.1f} | "
                        f"{max(errors[i], key=abs):+.1f} |")
    worst = max(abs(e) for row in errors for e in row)
    sections += ["", f"{len(frames)} frames; carrier {min(carriers):.0f}..{max(carriers):.0f} Hz (38 400 set); "
                 f"gap between frames {min(gaps):.0f}..{max(gaps):.0f} us (63 000 set); worst duration error "
                 f"{worst:.1f} us ({worst / min(ML_L3_US):.1%} of the shortest entry).", ""]

    # 4. Twin speed: a full 6561-capture session, and the same 121-capture plan as simavr.
    rig = load_rig(rig_path)
    t = time.perf_counter()
    full = build_plan(rig, "full", "shift")
    plan_s = time.perf_counter() - t
    lines = session_gcode(full, rig)
    twin = FirmwareTwin()
    t = time.perf_counter()
    link = RigLink(TwinPort(twin)).connect()
    errs = run_lines(link, lines)
    twin_wall = time.perf_counter() - t
    assert errs == [] and twin.shutters_total == len(full.captures)

    quick = load_rig(quick_rig(rig_path, tmp_path))
    small = build_plan(quick, "filipA:filipA", "shift")
    small_lines = session_gcode(small, quick)
    twin_small = FirmwareTwin(rig_model(quick))
    t = time.perf_counter()
    run_lines(RigLink(TwinPort(twin_small)).connect(), small_lines)
    twin_small_wall = time.perf_counter() - t
    with SimavrRig(firmware_elf, quick) as sim:
        t = time.perf_counter()
        with RigLink(sim.path) as slink:
            run_lines(slink, small_lines)
        simavr_wall = time.perf_counter() - t
        simavr_sim = sim.sim_time()
    sections += [
        "### Speed", "",
        "| run | captures | G-code lines | simulated time (s) | wall time (s) | simulated / wall |",
        "|---|---:|---:|---:|---:|---:|",
        f"| twin, `full` (ubo81 x ubo81) | {len(full.captures)} | {len(lines)} | {twin.time:.0f} | {twin_wall:.2f} | "
        f"{twin.time / twin_wall:.0f}x |",
        f"| twin, filipA:filipA, quick rig | {len(small.captures)} | {len(small_lines)} | {twin_small.time:.1f} | "
        f"{twin_small_wall:.3f} | {twin_small.time / twin_small_wall:.0f}x |",
        f"| simavr, filipA:filipA, quick rig | {len(small.captures)} | {len(small_lines)} | {simavr_sim:.1f} | "
        f"{simavr_wall:.1f} | {simavr_sim / simavr_wall:.1f}x |",
        "",
        f"The twin runs a whole 6561-capture session's motion in {twin_wall:.1f} s "
        f"(planning it took {plan_s:.1f} s more): {twin.time / twin_wall:.0f} times faster than the rig would, "
        f"and {simavr_wall / twin_small_wall:.0f} times faster than simavr on the same 121-capture job. "
        f"The plan's own motion estimate for `full` is {full.motion_time_s:.0f} s (the twin's clock, with "
        f"homing, settle, the exposure holds and IR frames: {twin.time:.0f} s). simavr runs as fast as the "
        f"host lets it, so its ratio follows the machine's load: {os.getloadavg()[0]:.1f} (1 min) at the end "
        "of this run, on 2 cores.",
    ]
    write_section("simavr", "\n".join(sections))
