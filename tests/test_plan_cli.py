"""`btfrig plan`: JSON summary, files, and one-line errors with a non-zero exit."""

from __future__ import annotations

import argparse
import json

import pytest

from btfrig.commands import plan as plan_command
from btfrig.planning.plan_file import load_plan
from btfrig.rig import load_rig


def run(argv: list[str]) -> int:
    # The command module as the dispatcher mounts it (btfrig.cli builds the same parser).
    parser = argparse.ArgumentParser(prog="btfrig")
    plan_command.register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_json_summary_of_the_pre_scan(capsys, tmp_path, monkeypatch, rig_path):
    monkeypatch.chdir(tmp_path)  # the default rig is found from anywhere
    assert run(["plan", "--scheme", "azari22:azari22", "--json", "--out", "p.yaml", "--plot", "p.png"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["captures"] == 484 and out["shifted"] == 22
    assert out["skipped"] == 0 and out["unreachable"] == 0
    assert out["max_angle_error_deg"] <= out["angle_error_bound_deg"]
    assert out["motion_time_s"] < 0.6 * out["naive_motion_time_s"]
    assert out["total_time_s"] > out["motion_time_s"]
    assert out["rig_sha256"] == load_rig(rig_path).sha256
    assert len(load_plan(tmp_path / "p.yaml").captures) == 484
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_skip_policy_and_human_summary(capsys):
    assert run(["plan", "--scheme", "btf-a", "--policy", "skip"]) == 0
    out = capsys.readouterr().out
    assert "110 captures" in out and "11 skipped" in out


@pytest.mark.parametrize("scheme", ["nonsense", "ubo81:"])
def test_unknown_scheme_is_one_line_and_exit_1(capsys, scheme):
    assert run(["plan", "--scheme", scheme]) == 1
    err = capsys.readouterr().err
    assert err.startswith("btfrig plan: error: ") and "scheme" in err
    assert err.count("\n") == 1


def test_bad_rig_file_is_one_line_and_exit_1(capsys, tmp_path, rig_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(rig_path.read_text().replace("microsteps: 16", "microsteps: 17", 1))
    assert run(["plan", "--scheme", "btf-a", "--rig", str(bad), "--json"]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.startswith("btfrig plan: error: ") and "joints.S1.microsteps" in captured.err
    assert f"{bad}:" in captured.err and captured.err.count("\n") == 1


def test_unwritable_output_is_one_line_and_exit_1(capsys, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    assert run(["plan", "--scheme", "btf-a", "--out", str(blocker / "plan.yaml")]) == 1
    err = capsys.readouterr().err
    assert err.startswith("btfrig plan: error: cannot write") and err.count("\n") == 1


def test_through_the_btfrig_dispatcher(capsys):
    # The README's entry point: `btfrig plan ...` as the console script runs it.
    from btfrig.cli import main

    assert main(["plan", "--scheme", "btf-r", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert (out["captures"], out["shifted"], out["scheme"]) == (484, 22, "btf-r")


def test_plot_format_follows_the_suffix_and_a_bad_one_is_refused_before_planning(capsys, tmp_path):
    assert run(["plan", "--scheme", "filipA:filipA", "--plot", str(tmp_path / "p.svg")]) == 0
    assert b"<svg" in (tmp_path / "p.svg").read_bytes()[:400]
    capsys.readouterr()
    assert run(["plan", "--scheme", "filipA:filipA", "--out", str(tmp_path / "p.yaml"),
                "--plot", str(tmp_path / "p.jpg")]) == 1
    err = capsys.readouterr().err
    assert "p.jpg" in err and "'.jpg'" in err and ".png" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "p.yaml").exists() and not (tmp_path / "p.jpg").exists()
