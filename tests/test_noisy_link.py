"""Done-when of issue 9's link: the filipA x filipA session (121 captures) through a
relay that flips bits in the host's bytes and drops whole lines, on the twin and on the
firmware in simavr. Every capture is shot once, at its pose (the simulator's own
shutter events, with the motors' physical steps, are compared with the plan); at 5 %
the run may stop, with a message, but never with a wrong shot.

The twin runs the issue's full matrix (10 seeds at 0.1 % and at 1 %, 0.1 % dropped
lines); the firmware runs one seed at 1 % here, and the full matrix in
tests/bench/bench_noisy_link.py (figures in docs/benchmarks.md)."""

from __future__ import annotations

from pathlib import Path

import pytest

from btfrig_sim.noisy_relay import NoisyRelay
from btfrig_sim.simavr import SimavrRig
from btfrig_sim.twin.rig import TwinRig
from tests.noisyrun import run_noisy, wrong_shots
from tests.simrun import quick_filipA_plan

DROP = 0.001


@pytest.fixture(scope="module")
def planned(rig_path: Path, tmp_path_factory: pytest.TempPathFactory):
    return quick_filipA_plan(rig_path, tmp_path_factory.mktemp("plan"))


def check_complete(run, plan) -> None:
    assert run.finished, run.error
    assert wrong_shots(run, plan) == []
    assert len(run.shots) == len(plan.captures) == 121


@pytest.mark.parametrize("corrupt", [0.001, 0.01])
@pytest.mark.parametrize("seed", range(10))
def test_twin_session_through_a_noisy_relay_shoots_every_capture_once_at_its_pose(planned, corrupt, seed) -> None:
    rig, plan = planned
    with TwinRig(rig) as twin:
        run = run_noisy(twin, rig, plan, corrupt=corrupt, drop=DROP, seed=seed)
    check_complete(run, plan)
    assert run.flipped_bytes > 0  # the relay did damage the lines


@pytest.mark.parametrize("seed", range(3))
def test_at_5_percent_a_twin_run_finishes_or_stops_clearly_never_shooting_wrong(planned, seed) -> None:
    rig, plan = planned
    with TwinRig(rig) as twin:
        run = run_noisy(twin, rig, plan, corrupt=0.05, drop=DROP, seed=seed)
    assert wrong_shots(run, plan) == []
    if not run.finished:
        assert run.error and "\n" not in run.error
        assert "line" in run.error  # names the line it gave up on


@pytest.mark.firmware
def test_firmware_session_through_a_noisy_relay_shoots_every_capture_once_at_its_pose(planned, firmware_elf) -> None:
    rig, plan = planned
    with SimavrRig(firmware_elf, rig) as sim:
        run = run_noisy(sim, rig, plan, corrupt=0.01, drop=DROP, seed=0)
    check_complete(run, plan)


def test_the_relay_is_seeded_and_damages_at_its_rates(planned) -> None:
    """Same seed, same damage; rates near what was asked (flips per byte, drops per line)."""
    rig, _ = planned
    lines = [f"N{i} G1 X{i % 7}.125 Y-3.5*{i % 100}\r\n".encode() for i in range(4000)]
    damage = []
    for _ in range(2):
        with TwinRig(rig) as twin:
            relay = NoisyRelay(twin.path, corrupt_rate=0.01, drop_rate=0.01, seed=5)
            damage.append([relay._damage(line) for line in lines])
            relay.stop()
    assert damage[0] == damage[1]
    stats = relay.stats
    assert 0.007 < stats.flipped_bytes / stats.bytes < 0.013
    assert 0.006 < stats.dropped_lines / stats.lines < 0.014
    # One bit per damaged byte.
    for sent, got in zip(lines, damage[0]):
        if got:
            assert all(bin(a ^ b).count("1") <= 1 for a, b in zip(sent, got))
