"""Pronterface's host core (Printrun's printcore) drives both simulated rigs unchanged."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from printrun import gcoder
from printrun.printcore import printcore

from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig
from tests.thirdparty_noisy import relative_job, run_printcore

JOB = ["G28 X", "G1 X10 Y5 A30 F3000", "M400", "M240 P10", "M114", "M355 S1", "M355 S0"]


def run_job(port: str, timeout_s: float = 60.0) -> list[str]:
    received: list[str] = []
    done = threading.Event()
    core = printcore()
    core.recvcb = lambda line: received.append(line.strip())
    core.endcb = done.set
    core.connect(port, 115200)
    try:
        deadline = time.monotonic() + timeout_s
        while not core.online:
            assert time.monotonic() < deadline, f"printcore never came online on {port}: {received}"
            time.sleep(0.05)
        core.startprint(gcoder.LightGCode(JOB))
        job_thread = core.print_thread
        assert done.wait(timeout_s), f"the job did not finish: {received[-5:]}"
        # printcore calls endcb before its print thread restarts the sender thread; a
        # disconnect in between would join a sender that has not started yet.
        job_thread.join(timeout_s)
        # The last line's ok can arrive just after the end of the job; wait for it.
        while not (received and "echo:Light: off" in received and received[-1].startswith("ok")
                   and received.index("echo:Light: off") < len(received) - 1):
            assert time.monotonic() < deadline, f"no ok after the last line: {received[-5:]}"
            time.sleep(0.02)
    finally:
        core.disconnect()
    # printcore polls with M105 until it has seen `start`; how many of those `ok T:0`
    # answers arrive depends on timing, like the busy keepalives.
    return [r for r in received if r and not r.startswith(("echo:busy", "ok T:"))]


def check(received: list[str]) -> None:
    assert received[0] == "start"
    assert "echo:Shutter:1" in received
    assert "X:10.0125 Y:4.9500 Z:0.0000 A:30.0038 Count X:89 Y:44 Z:0 A:3556" in received
    assert "echo:Light: on" in received and "echo:Light: off" in received
    assert not [r for r in received if r.startswith("Error")]


def test_printcore_runs_a_job_on_the_twin() -> None:
    with TwinRig() as twin:
        got = run_job(twin.path)
        assert twin.shutters() == 1
    check(got)


@pytest.mark.firmware
def test_printcore_runs_the_same_job_on_the_firmware(firmware_elf: Path) -> None:
    with SimavrRig(firmware_elf) as sim:
        got = run_job(sim.path)
        assert sim.shutters() == 1
    check(got)
    with TwinRig() as twin:
        assert run_job(twin.path) == got


@pytest.mark.parametrize("seed", range(2))
def test_printcore_through_a_noisy_line_finishes_where_its_job_ends_without_overflow(seed) -> None:
    """A 300-line job of relative moves through the corrupting relay at 1 % (issue 17):
    printcore sends a line on every Resend and every ok, so a firmware that answered
    every line behind a damaged one with another Resend drove it past the receive ring
    (16-37 overflows a run); a garble that no longer parses ran as a refusal, and the
    move was lost; a lost line end, or a garbled byte quoted back, hung it. Now the job
    ends where it should, with no overflow and no hang. (Dropped lines still hang
    printcore, which has no reply timeout: the bench counts them, docs/benchmarks.md.)"""
    job = relative_job(300)
    with TwinRig() as twin:
        run = run_printcore(twin, job, corrupt=0.01, drop=0.0, seed=seed, hang_s=30.0)
    assert run.resend_requests > 10  # the line was noisy
    assert not run.hang and run.finished
    assert run.overflows == 0
    assert run.right_position or run.undetectable, (run.final_steps, run.want_steps)
