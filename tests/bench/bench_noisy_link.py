"""The noisy link, the issue's whole matrix: the filipA x filipA session (121 captures)
through the corrupting relay, 10 seeds at 0.1 % and at 1 % corrupted bytes with 0.1 %
dropped lines, on the twin and on the firmware in simavr (as fast as it runs), plus
three seeds at 5 %. For each cell: runs finished, wrong shots (must be 0), resends per
session line, re-moves, and wall time. The baseline is the same session with no damage.

Run: `.venv/bin/python -m pytest -q tests/bench/bench_noisy_link.py -s` (the firmware
runs take a minute or two each; `make test` runs the twin matrix and one firmware seed).
"""

from __future__ import annotations

import statistics
from pathlib import Path

from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig
from tests.bench.report import write_section
from tests.noisyrun import run_noisy, wrong_shots
from tests.simrun import quick_filipA_plan

SEEDS = range(10)
DROP = 0.001


def _cell(runs, plan) -> str:
    done = sum(r.finished for r in runs)
    wrong = sum(len(wrong_shots(r, plan)) for r in runs)
    rpl = [r.resends_per_line for r in runs]
    wall = [r.wall_s for r in runs]
    removes = sum(r.removes for r in runs)
    return (f"{done}/{len(runs)} | {wrong} | {statistics.mean(rpl):.3f} ({min(rpl):.3f}..{max(rpl):.3f}) | "
            f"{removes} | {statistics.mean(wall):.1f} ({min(wall):.1f}..{max(wall):.1f})")


def test_noisy_link_matrix(rig_path: Path, firmware_elf: Path, tmp_path: Path) -> None:
    rig, plan = quick_filipA_plan(rig_path, tmp_path)
    sims = {"twin": lambda: TwinRig(rig), "firmware (simavr)": lambda: SimavrRig(firmware_elf, rig)}
    rows = ["| simulator | corrupted bytes | finished | wrong shots | resends per line, mean (min..max) | "
            "re-moves | wall s, mean (min..max) |", "|---|---:|---:|---:|---:|---:|---:|"]
    for name, make in sims.items():
        for corrupt, seeds in ((0.0, range(1)), (0.001, SEEDS), (0.01, SEEDS), (0.05, range(3))):
            runs = []
            for seed in seeds:
                with make() as sim:
                    runs.append(run_noisy(sim, rig, plan, corrupt=corrupt, drop=DROP if corrupt else 0.0, seed=seed))
                print(name, corrupt, seed, runs[-1].finished, runs[-1].error[:100], f"{runs[-1].wall_s:.1f} s",
                      flush=True)
            for r in runs:
                assert wrong_shots(r, plan) == [], (name, corrupt, r.seed)
                if corrupt < 0.05:
                    assert r.finished, (name, corrupt, r.seed, r.error)
            rows.append(f"| {name} | {corrupt:.1%} | " + _cell(runs, plan) + " |")
    lines = runs[0].lines
    write_section("noisy-link", "\n".join([
        "## Noisy link (`tests/bench/bench_noisy_link.py`)", "",
        f"The filipA x filipA session ({lines} G-code lines, 121 captures, quick rig settings) through "
        "`btfrig_sim.noisy_relay`: each host byte gets one bit flipped at the given rate, and 0.1 % of the "
        "host's lines are dropped whole (none in the 0 % baseline row). The rig client checks every pose "
        "(`M114`) and every shot (the shutter counter). 'Wrong shots' compares the simulator's own shutter "
        "events (physical motor steps) with the plan, capture by capture. Resends per line count every "
        "copy sent again (line errors, silences) over the session's lines; the verification queries "
        "(M114, M241, M503) are extra lines. At 5 % a run may stop with a message (too many garbled copies "
        "of one line); it never shoots wrong.", "", *rows, ""]))
