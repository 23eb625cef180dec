"""`btfrig rig ...` on the twin (`--device sim`): each action through the typed client,
its result checked by the simulator's own view, and bad input refused in one line
before anything connects."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from btfrig.planning.joint_steps import angle_to_steps
from btfrig.rig import load_rig


def rig_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "btfrig.cli", "rig", *args], capture_output=True, text=True,
                          timeout=120)


def test_status_reports_counts_shutters_and_switches_by_joint() -> None:
    done = rig_cli("status", "--device", "sim", "--json")
    assert done.returncode == 0, done.stderr
    status = json.loads(done.stdout)
    assert status["counts"] == {"S1": 0, "S2": 0, "S3": 0, "S4": 0}
    assert status["shutters"] == 0
    assert set(status["endstops"]) == {"x_min", "x_max", "y_min", "y_max", "a_min", "a_max"}
    assert status["firmware"].startswith("echo:btfrig firmware")


@pytest.mark.parametrize("args, key, want", [
    (["home"], "counts", {"S1": -729, "S2": -729, "S3": 0, "S4": 948}),  # the switch coordinates
    (["move", "S1=10", "S4=45"], "counts", None),
    (["move", "S2=-44", "--steps"], "counts", {"S1": 0, "S2": -44, "S3": 0, "S4": 0}),
    (["shutter", "--settle-ms", "10"], "shutters", 1),
    (["light", "on"], "light", "on"),
])
def test_each_action_is_done_and_checked(args, key, want, rig_path) -> None:
    done = rig_cli(*args, "--device", "sim", "--json")
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout)[key]
    if want is None:  # degrees: the rig file's rounding of 10 and 45 degrees
        rig = load_rig(rig_path)
        want = {"S1": angle_to_steps(rig.joints["S1"], 10), "S2": 0, "S3": 0,
                "S4": angle_to_steps(rig.joints["S4"], 45)}
    assert got == want


@pytest.mark.parametrize("args, message", [
    (["move", "S9=1"], "'S9=1' is not JOINT=VALUE"),
    (["move", "S1=500"], "outside S1's travel"),
    (["move", "S1=abc"], "'abc' is not a number"),
    (["light", "dim"], "say on or off"),
    (["home", "now"], "home takes no arguments"),
])
def test_bad_input_is_one_line_before_connecting(args, message) -> None:
    done = rig_cli(*args, "--device", "/dev/no-such-port")  # never opened: refused first
    assert done.returncode == 2
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1, done.stderr


def test_a_missing_port_is_named() -> None:
    done = rig_cli("status", "--device", "/dev/no-such-port")
    assert done.returncode == 2 and "/dev/no-such-port" in done.stderr
