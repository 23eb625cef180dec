"""The noisy link, the issue's whole matrix: the filipA x filipA session (121 captures)
through the corrupting relay, 10 seeds at 0.1 % and at 1 % corrupted bytes with 0.1 %
dropped lines, on the twin and on the firmware in simavr (as fast as it runs), plus
three seeds at 5 %. For each cell: runs finished, wrong shots (must be 0), resends per
session line, re-moves, wall time and simulated time. The baseline is the same session
with no damage.

Run: `nice -n 10 .venv/bin/python -m pytest -q tests/bench/bench_noisy_link.py -s`
(a firmware run is 140-200 simulated seconds; simavr runs 2-3x real time at load 4 on 2
cores and about half of real time at load 12, so the 24 firmware runs took 53 min on a
shared machine; `make test` runs the twin matrix and one firmware seed). `BTFRIG_NOISY_SIDES=firmware` runs one side only. Each
run is appended as one JSON line to `build/bench-noisy-link.jsonl` (or `$BTFRIG_NOISY_LOG`) as it ends;
`BTFRIG_NOISY_FROM_LOG=1` writes the section from that log without running anything
(for a matrix cut short: the table then says how many runs each cell had).

The table is written before the checks, so a failing run still leaves its figures
(and its message) in docs/benchmarks.md; the test then fails naming it.
"""

from __future__ import annotations

import json
import os
import re
import statistics
import time
from pathlib import Path

from btfrig.link.plan_gcode import session_gcode
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig
from tests.bench.report import write_section
from tests.noisyrun import run_noisy, wrong_shots
from tests.simrun import quick_filipA_plan

SEEDS = range(10)
DROP = 0.001
CELLS = ((0.0, range(1)), (0.001, SEEDS), (0.01, SEEDS), (0.05, range(3)))
SIDES = ("twin", "firmware (simavr)")
LOG = Path(os.environ.get("BTFRIG_NOISY_LOG") or Path(__file__).resolve().parents[2] / "build" / "bench-noisy-link.jsonl")


def _span(values: list[float], fmt: str) -> str:
    return f"{statistics.mean(values):{fmt}} ({min(values):{fmt}}..{max(values):{fmt}})"


def _cell(records: list[dict]) -> str:
    done = sum(r["finished"] for r in records)
    wrong = sum(len(r["wrong"]) for r in records)
    removes = sum(r["removes"] for r in records)
    sim = [r["sim_s"] for r in records if r.get("sim_s") is not None]
    return " | ".join([f"{done}/{len(records)}", str(wrong), _span([r["resends_per_line"] for r in records], ".3f"),
                       str(removes), _span([r["wall_s"] for r in records], ".1f"), _span(sim, ".1f") if sim else "—"])


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


def _record(name: str, corrupt: float, seed: int, run, wrong: list[str]) -> dict:
    return {"sim": name, "corrupt": corrupt, "seed": seed, "finished": run.finished, "error": run.error,
            "wrong": wrong, "resends_per_line": run.resends_per_line, "removes": run.removes,
            "reshoots": run.reshoots, "wall_s": run.wall_s, "sim_s": run.sim_s,
            "link": run.link_stats, "load": _load(), "time": time.strftime("%Y-%m-%d %H:%M:%S")}


def _problems(r: dict) -> list[str]:
    where = f"{r['sim']} {r['corrupt']:.1%} seed {r['seed']}"
    out = [f"{where}: wrong shots {r['wrong'][:3]}"] if r["wrong"] else []
    if r["corrupt"] < 0.05 and not r["finished"]:
        out.append(f"{where}: did not finish: {r['error']}")
    if not r["finished"] and (not r["error"] or "\n" in r["error"]):
        out.append(f"{where}: stopped without a one-line message")
    return out


def write_report(records: list[dict], lines: int) -> None:
    """The section of docs/benchmarks.md, from the runs' records (as logged) and the
    session's number of G-code lines."""
    rows = ["| simulator | corrupted bytes | finished | wrong shots | resends per line, mean (min..max) | "
            "re-moves | wall s, mean (min..max) | simulated s, mean (min..max) |",
            "|---|---:|---:|---:|---:|---:|---:|---:|"]
    notes = []
    for name in SIDES:
        mine = [r for r in records if r["sim"] == name]
        if not mine:
            continue
        for corrupt, seeds in CELLS:
            cell = [r for r in mine if r["corrupt"] == corrupt]
            if cell:
                rows.append(f"| {name} | {corrupt:.1%} | " + _cell(cell) + " |")
            if len(cell) < len(seeds):
                notes.append(f"- {name}, {corrupt:.1%}: {len(cell)} of {len(seeds)} runs (the matrix was cut short).")
            notes += [f"- {name}, 5 %, seed {r['seed']}: stopped with `{r['error']}`"
                      for r in cell if corrupt >= 0.05 and not r["finished"]]
        loads = [r["load"] for r in mine]
        when = f" from {mine[0]['time']} to {mine[-1]['time']} UTC" if "time" in mine[0] else ""
        notes.append(f"- {name}: {sum(r['wall_s'] for r in mine):.0f} s of runs{when}; load average (1/5/15 min) "
                     f"after each run from {loads[0]} to {loads[-1]}, at most "
                     f"{max(float(x.split('/')[0]) for x in loads):.1f} (1 min).")
    write_section("noisy-link", "\n".join([
        "## Noisy link (`tests/bench/bench_noisy_link.py`)", "",
        f"The filipA x filipA session ({lines} G-code lines, 121 captures, quick rig settings) through "
        "`btfrig_sim.noisy_relay`: each host byte gets one bit flipped at the given rate, and 0.1 % of the "
        "host's lines are dropped whole (none in the 0 % baseline row). The rig client checks every pose "
        "(`M114`) and every shot (the shutter counter). 'Wrong shots' compares the simulator's own shutter "
        "events (physical motor steps) with the plan, capture by capture. Resends per line count every "
        "copy sent again (line errors, silences) over the session's lines; the verification queries "
        "(M114, M241, M503) are extra lines. Simulated time is the simulator's clock at the end of the "
        "run. The twin's waits take no wall time; the firmware runs in simavr as fast as the machine lets "
        "it (not paced to real time), so its wall time is its simulated time stretched by the machine's "
        "load. At 5 % a run may stop with a message (too many garbled copies of one line); it never "
        "shoots wrong.", "", *rows, "", *notes, ""]))


def test_noisy_link_matrix(rig_path: Path, firmware_elf: Path, tmp_path: Path) -> None:
    rig, plan = quick_filipA_plan(rig_path, tmp_path)
    lines = len(session_gcode(plan, rig))
    if os.environ.get("BTFRIG_NOISY_FROM_LOG"):
        records = [json.loads(line) for line in LOG.read_text().splitlines() if line.strip()]
        write_report(records, lines)
        problems = [p for r in records for p in _problems(r)]
        assert not problems, problems
        return
    makers = {"twin": lambda: TwinRig(rig), "firmware (simavr)": lambda: SimavrRig(firmware_elf, rig)}
    wanted = os.environ.get("BTFRIG_NOISY_SIDES", "twin,firmware").split(",")
    LOG.parent.mkdir(parents=True, exist_ok=True)
    LOG.write_text("")
    records = []
    for name in SIDES:
        if name.split()[0] not in wanted:
            continue
        for corrupt, seeds in CELLS:
            for seed in seeds:
                with makers[name]() as sim:
                    run = run_noisy(sim, rig, plan, corrupt=corrupt, drop=DROP if corrupt else 0.0, seed=seed)
                    run.sim_s = sim.sync()  # the simulator's own clock at the end
                records.append(_record(name, corrupt, seed, run, wrong_shots(run, plan)))
                with LOG.open("a") as f:
                    f.write(json.dumps(records[-1]) + "\n")
                print(name, corrupt, seed, run.finished, run.error[:100], f"{run.wall_s:.1f} s", flush=True)
    write_report(records, lines)
    problems = [p for r in records for p in _problems(r)]
    assert not problems, problems


HOST_CELLS = ((0.01, range(3)), (0.05, range(3)))
HOST_LOG = LOG.with_name("bench-noisy-hosts.jsonl")


def _same_number(entry: str) -> bool:
    """An undetectable-garble note whose line kept its number (records logged before
    thirdparty_noisy.undetectable() compared with the number sent hold others too)."""
    numbers = re.findall(r"'N(-?\d+) ", entry)
    return len(numbers) == 2 and numbers[0] == numbers[1]


def write_hosts_report(records: list[dict], job_lines: int) -> None:
    for r in records:
        r["undetectable"] = [u for u in r["undetectable"] if _same_number(u)]
    rows = ["| host | corrupted bytes | finished | right final position | overflows (total) | hangs | "
            "resend requests, mean | wall s, mean | wrong positions explained by XOR-valid garbles |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for host in ("printcore", "OctoPrint"):
        for corrupt, _ in HOST_CELLS:
            cell = [r for r in records if r["host"] == host and r["corrupt"] == corrupt]
            if not cell:
                continue
            wrong = [r for r in cell if not r["right"]]
            rows.append(f"| {host} | {corrupt:.0%} | {sum(r['finished'] for r in cell)}/{len(cell)} | "
                        f"{len(cell) - len(wrong)}/{len(cell)} | {sum(r['overflows'] for r in cell)} | "
                        f"{sum(r['hang'] for r in cell)} | {statistics.mean(r['resends'] for r in cell):.0f} | "
                        f"{statistics.mean(r['wall_s'] for r in cell):.1f} | "
                        f"{sum(bool(r['undetectable']) for r in wrong)}/{len(wrong)} |")
    notes = [f"- {r['host']} {r['corrupt']:.0%} seed {r['seed']}: did not finish: {r['note'] or 'hang'}"
             for r in records if not r["finished"]]
    notes += [f"- {r['host']} {r['corrupt']:.0%} seed {r['seed']}: end position off; the relay's log has "
              f"{r['undetectable'][0]}" for r in records if r["finished"] and not r["right"] and r["undetectable"]][:6]
    write_section("noisy-link-hosts", "\n".join([
        "## Noisy link, third-party hosts (`tests/bench/bench_noisy_link.py::test_third_party_hosts`)", "",
        f"Printrun's printcore and OctoPrint 1.11 (its own venv) drive a {job_lines}-line job of relative moves "
        "(`tests/thirdparty_noisy.py`: every move lost, garbled or run twice shows in the end position) on "
        "the twin, through the corrupting relay (bytes only, no dropped lines: printcore has no reply "
        "timeout, so a line dropped whole hangs it on any firmware). Three seeds a cell. Overflows are the "
        "firmware's `echo:Serial receive overflow` lines, counted by the relay; a hang is 30 s without a "
        "byte from the rig (printcore) or a print not over after 300 s (OctoPrint). Both keep Marlin's "
        "XOR, so a garble that keeps the XOR and still parses (`A1.666` as `A1.662`) runs as it arrived: "
        "the last column says how many wrong end positions the relay's log explains that way (our host "
        "asks for the CRC-32 instead).", "",
        "Before this change: issue 17 reports 16 to 37 overflows a printcore run at 1 % and one hang in "
        "three, garbles that no longer parsed run as refusals and their moves lost. Measured once at "
        "commit dc08ebf (the parent of this work: `git worktree add /tmp/old dc08ebf`, the same job, "
        "seeds 0-2 at 1 %, bytes only): 0 of 3 finished, 3 hangs after 33-34 s (a line end flipped "
        "into another byte, and printcore's reader thread stopping at a quoted garbled byte it could "
        "not decode as UTF-8), 0 overflows before the hang, every end position wrong.", "", *rows, "", *notes, "",
        "Rerun: `nice -n 10 .venv/bin/python -m pytest -q -s tests/bench/bench_noisy_link.py -k third_party` "
        "(needs `make octoprint`).", ""]))


def test_third_party_hosts(tmp_path: Path) -> None:
    from tests.octoprint_server import OCTOPRINT_VENV, OctoPrint
    from tests.thirdparty_noisy import relative_job, run_octoprint, run_printcore

    job = relative_job(300)
    HOST_LOG.parent.mkdir(parents=True, exist_ok=True)
    if not os.environ.get("BTFRIG_NOISY_FROM_LOG"):
        HOST_LOG.write_text("")
        server = OctoPrint(tmp_path / "octoprint") if (OCTOPRINT_VENV / "bin" / "octoprint").exists() else None
        try:
            for host in ("printcore", "OctoPrint"):
                if host == "OctoPrint" and server is None:
                    continue
                for corrupt, seeds in HOST_CELLS:
                    for seed in seeds:
                        with TwinRig() as twin:
                            if host == "printcore":
                                run = run_printcore(twin, job, corrupt=corrupt, drop=0.0, seed=seed, hang_s=30.0)
                            else:
                                run = run_octoprint(server, twin, job, corrupt=corrupt, drop=0.0, seed=seed)
                        rec = {"host": host, "corrupt": corrupt, "seed": seed, "finished": run.finished,
                               "hang": run.hang, "right": run.right_position, "overflows": run.overflows,
                               "resends": run.resend_requests, "wall_s": run.wall_s,
                               "undetectable": run.undetectable[:3], "note": run.note,
                               "final": run.final_steps, "want": run.want_steps}
                        with HOST_LOG.open("a") as f:
                            f.write(json.dumps(rec) + "\n")
                        print(rec, flush=True)
        finally:
            if server is not None:
                server.stop()
    records = [json.loads(line) for line in HOST_LOG.read_text().splitlines() if line.strip()]
    write_hosts_report(records, len(job.lines))
    assert all(r["overflows"] == 0 for r in records), [r for r in records if r["overflows"]]
    # A wrong end position only where an XOR-valid garble that still parses explains it.
    assert all(r["right"] or r["undetectable"] for r in records if r["finished"])
