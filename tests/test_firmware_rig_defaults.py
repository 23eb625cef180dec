"""The firmware's factory defaults (firmware/src/core/rig_defaults.h) follow the rig file."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import yaml

GENERATOR = Path("firmware") / "tools" / "gen_rig_defaults.py"


def _run(repo: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, str(repo / GENERATOR), *args], cwd=repo, capture_output=True, text=True
    )


def test_committed_header_matches_default_rig(repo: Path) -> None:
    result = _run(repo, "--check")
    assert result.returncode == 0, result.stderr


def test_header_carries_the_light_gear_and_limits(repo: Path) -> None:
    header = (repo / "firmware" / "src" / "core" / "rig_defaults.h").read_text()
    assert "kDrivenTeeth[4] = {1, 1, 1, 120};" in header
    assert "kPinionTeeth[4] = {1, 1, 1, 9};" in header
    assert "kTravelMinUdeg[4] = {-80000000, -80000000, -370000000, 10000000};" in header
    assert "kHasEndstop[4] = {true, true, false, true};" in header


def test_check_fails_when_the_rig_changes(repo: Path, rig_path: Path, tmp_path: Path) -> None:
    rig = yaml.safe_load(rig_path.read_text())
    rig["joints"]["S4"]["gear"]["driven_teeth"] = 100
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump(rig))
    result = _run(repo, "--check", "--rig", str(changed))
    assert result.returncode == 1
    assert "out of date" in result.stderr


def test_generated_header_follows_a_changed_rig(repo: Path, rig_path: Path, tmp_path: Path) -> None:
    rig = yaml.safe_load(rig_path.read_text())
    rig["joints"]["S1"]["max_speed_deg_s"] = 12.345678
    changed = tmp_path / "changed.yaml"
    changed.write_text(yaml.safe_dump(rig))
    header = tmp_path / "rig_defaults.h"
    assert _run(repo, "--rig", str(changed), "--header", str(header)).returncode == 0
    assert "kMaxSpeedUdegS[4] = {12345678, 40000000, 60000000, 15000000};" in header.read_text()


def test_a_value_the_firmware_cannot_hold_is_named(repo: Path, rig_path: Path, tmp_path: Path) -> None:
    rig = yaml.safe_load(rig_path.read_text())
    rig["joints"]["S2"]["travel_deg"]["min"] = -80.1234567
    changed = tmp_path / "bad.yaml"
    changed.write_text(yaml.safe_dump(rig))
    result = _run(repo, "--rig", str(changed), "--header", str(tmp_path / "h.h"))
    assert result.returncode == 1
    assert "joints.S2.travel_deg.min" in result.stderr
    assert "more than 6 decimals" in result.stderr


def test_a_rewired_joint_is_refused(repo: Path, rig_path: Path, tmp_path: Path) -> None:
    rig = yaml.safe_load(rig_path.read_text())
    rig["joints"]["S4"]["ramps_socket"] = "E1"
    changed = tmp_path / "bad.yaml"
    changed.write_text(yaml.safe_dump(rig))
    result = _run(repo, "--rig", str(changed), "--header", str(tmp_path / "h.h"))
    assert result.returncode == 1
    assert "joints.S4" in result.stderr and "E1" in result.stderr


def test_generating_the_header_writes_it_whole_and_leaves_no_temporary(repo: Path, tmp_path: Path) -> None:
    header = tmp_path / "rig_defaults.h"
    header.write_text("stale\n")
    result = _run(repo, "--header", str(header))
    assert result.returncode == 0, result.stderr
    assert header.read_text() == (repo / "firmware" / "src" / "core" / "rig_defaults.h").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rig_defaults.h"]



def test_a_switch_on_a_socket_without_switch_inputs_is_refused(repo: Path, rig_path: Path, tmp_path: Path) -> None:
    rig = yaml.safe_load(rig_path.read_text())
    rig["joints"]["S3"]["endstop"] = dict(rig["joints"]["S1"]["endstop"])
    changed = tmp_path / "bad.yaml"
    changed.write_text(yaml.safe_dump(rig))
    result = _run(repo, "--rig", str(changed), "--header", str(tmp_path / "h.h"))
    assert result.returncode == 1
    assert "joints.S3.endstop: socket Z has no switch inputs" in result.stderr
