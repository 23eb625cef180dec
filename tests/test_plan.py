"""Plans: counts per policy, self-description, steps that really reach the targets, files."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml

from btfrig.planning import joint_steps, kinematics
from btfrig.planning.capture_time import ShutterTiming
from btfrig.errors import ConfigError
from btfrig.planning.plan_file import Plan, load_plan, save_plan
from btfrig.planning.planner import build_plan
from btfrig.rig import JOINT_NAMES, load_rig


@pytest.fixture(scope="module")
def rig(rig_path):
    return load_rig(rig_path)


@pytest.fixture(scope="module")
def pre_scan(rig):
    return build_plan(rig, "azari22:azari22", "shift")


@pytest.fixture(scope="module")
def full_shift(rig):
    return build_plan(rig, "full", "shift")


@pytest.fixture(scope="module")
def full_skip(rig):
    return build_plan(rig, "full", "skip")


def test_full_bonn_set_counts(full_shift, full_skip):
    assert len(full_shift.captures) == 6561 and len(full_shift.shifted) == 81
    assert not full_shift.skipped and not full_shift.unreachable
    assert len(full_skip.captures) == 6480 and len(full_skip.skipped) == 81
    assert {d.reason for d in full_skip.skipped} == {"coincident"}
    assert all(d.light_index == d.view_index for d in full_skip.skipped)
    assert full_shift.motion_time_s < full_shift.naive_motion_time_s


def test_every_pair_appears_once(full_shift):
    pairs = {(c.light_index, c.view_index) for c in full_shift.captures}
    assert len(pairs) == 6561
    assert [c.index for c in full_shift.captures] == list(range(6561))


def test_pre_scan_plan(rig, pre_scan):
    s = pre_scan.summary()
    assert (s["captures"], s["shifted"], s["skipped"], s["unreachable"]) == (484, 22, 0, 0)
    assert s["max_angle_error_deg"] <= joint_steps.half_step_error_bound_deg(rig)
    assert pre_scan.motion_time_s < 0.6 * pre_scan.naive_motion_time_s
    # The session: the moves, and per capture settle + trigger + exposure + hold (no wait
    # for the camera's 15-frame buffer: its 1.5 s card writes keep up); within the 3 %
    # the session may add to moves + settle + one exposure per capture (issue 10).
    shot = ShutterTiming.from_rig(rig)
    moving = sum(1 for c in pre_scan.captures if c.move_time_s > 0)
    assert pre_scan.total_time_s == pytest.approx(pre_scan.motion_time_s - moving * rig.timing.settle_s + 484 * shot.shot_s)
    assert pre_scan.total_time_s <= 1.03 * (pre_scan.motion_time_s + 484 * rig.camera.exposure_s)
    assert pre_scan.rig_sha256 == rig.sha256 and pre_scan.rig_path == str(rig.path)
    assert (pre_scan.scheme, pre_scan.policy) == ("azari22:azari22", "shift")


def test_steps_are_the_truth_of_every_capture(rig, pre_scan):
    steps = np.array([[c.steps[n] for n in JOINT_NAMES] for c in pre_scan.captures])
    deg = joint_steps.steps_to_degrees(rig, steps)
    assert np.array_equal(deg, np.array([[c.joint_deg[n] for n in JOINT_NAMES] for c in pre_scan.captures]))
    for col, name in enumerate(JOINT_NAMES):
        lo, hi = joint_steps.target_steps(rig.joints[name])  # inside travel, with backlash room below
        assert steps[:, col].min() >= lo and steps[:, col].max() <= hi
        t_lo, t_hi = joint_steps.travel_steps(rig.joints[name])
        assert t_lo <= steps[:, col].min() - joint_steps.overshoot_steps(rig.joints[name]) and steps[:, col].max() <= t_hi
    wi, wo = kinematics.forward_many(rig, deg)
    ach = np.array([c.achieved.as_tuple() for c in pre_scan.captures])
    assert np.allclose(kinematics.angle_between(wi, kinematics.directions(ach[:, 0], ach[:, 1])), 0, atol=1e-9)
    assert np.allclose(kinematics.angle_between(wo, kinematics.directions(ach[:, 2], ach[:, 3])), 0, atol=1e-9)
    tgt = np.array([c.target.as_tuple() for c in pre_scan.captures])
    err = np.degrees(np.maximum(kinematics.angle_between(wi, kinematics.directions(tgt[:, 0], tgt[:, 1])),
                                kinematics.angle_between(wo, kinematics.directions(tgt[:, 2], tgt[:, 3]))))
    assert np.allclose(err, [c.angle_error_deg for c in pre_scan.captures], atol=1e-9)
    assert sum(c.move_time_s for c in pre_scan.captures) == pytest.approx(pre_scan.motion_time_s)


def test_shifted_lights_stand_just_clear_of_the_lens(rig, pre_scan):
    for c in pre_scan.shifted:
        assert c.requested.as_tuple()[:2] == c.requested.as_tuple()[2:] or c.requested.theta_i == c.requested.theta_o == 0
        wi = kinematics.direction(c.target.theta_i, c.target.phi_i)
        wo = kinematics.direction(c.target.theta_o, c.target.phi_o)
        sep = np.degrees(kinematics.angle_between(wi, wo))
        # the first S4 step clear of both the lens (10°) and the arm's backlash room (10.2°)
        assert rig.min_light_angle_deg <= sep < rig.min_light_angle_deg + 0.01
        assert c.target.theta_i <= 90
    unshifted = [c for c in pre_scan.captures if c.action == "none"]
    assert all(c.target == c.requested for c in unshifted)


def test_plan_file_round_trip(tmp_path, pre_scan):
    path = tmp_path / "sub" / "plan.yaml"
    save_plan(pre_scan, path)
    assert [p.name for p in path.parent.iterdir()] == ["plan.yaml"]  # no temporary left behind
    again = load_plan(path)
    assert again == pre_scan
    # The file is YAML (in JSON layout): a YAML parser reads the same data, floats included.
    text = path.read_text()
    assert yaml.safe_load(text) == json.loads(text)
    assert Plan.model_validate(yaml.safe_load(text)) == pre_scan
    # and a hand-written YAML plan (block style) loads as well
    block = tmp_path / "block.yaml"
    block.write_text(yaml.safe_dump(json.loads(text), sort_keys=False))
    assert load_plan(block) == pre_scan
    assert again.captures[17].steps == pre_scan.captures[17].steps
    assert isinstance(again.captures[0].steps["S4"], int)


def test_a_plan_carries_its_own_identity(tmp_path, pre_scan, rig):
    assert pre_scan.plan_sha256 == pre_scan.content_sha256() and len(pre_scan.plan_sha256) == 64
    path = tmp_path / "plan.yaml"
    save_plan(pre_scan, path)
    assert json.loads(path.read_text())["plan_sha256"] == pre_scan.plan_sha256
    # Content, not bytes: the same plan as block YAML with its keys reordered has the same identity.
    block = tmp_path / "block.yaml"
    block.write_text(yaml.safe_dump(json.loads(path.read_text()), sort_keys=True))
    assert load_plan(block).plan_sha256 == pre_scan.plan_sha256
    # Another plan (another policy) is another identity.
    assert build_plan(rig, "azari22:azari22", "skip").plan_sha256 != pre_scan.plan_sha256


def test_a_plan_changed_after_planning_is_refused_naming_file_key_and_line(tmp_path, pre_scan):
    path = tmp_path / "plan.yaml"
    save_plan(pre_scan, path)
    text = path.read_text()
    s4 = pre_scan.captures[0].steps["S4"]
    edited = text.replace(f'"S4": {s4}}}', f'"S4": {s4 + 1}}}', 1)  # one microstep on one capture
    assert edited != text
    path.write_text(edited)
    with pytest.raises(ConfigError) as err:
        load_plan(path)
    line = text[: text.index('"plan_sha256"')].count("\n") + 1
    msg = str(err.value)
    assert msg.startswith(f"{path}:{line}: plan_sha256: {pre_scan.plan_sha256[:12]}... does not match")
    assert "changed after planning" in msg and "\n" not in msg
    without = json.loads(text)
    del without["plan_sha256"]
    path.write_text(json.dumps(without))
    with pytest.raises(ConfigError, match=rf"^{path}: plan_sha256: missing key"):
        load_plan(path)


def test_plan_knows_its_rig(rig_path, tmp_path, pre_scan):
    pre_scan.check_rig(load_rig(rig_path))
    other = tmp_path / "other.yaml"
    other.write_text(rig_path.read_text().replace("settle_s: 0.5", "settle_s: 0.6"))
    with pytest.raises(ConfigError, match="does not match rig file"):
        pre_scan.check_rig(load_rig(other))


def test_bad_plan_file_names_key_and_line(tmp_path, pre_scan):
    path = tmp_path / "plan.yaml"
    save_plan(pre_scan, path)
    text = path.read_text().replace('"steps": {"S1":', '"steps": {"S9":', 1)
    path.write_text(text)
    with pytest.raises(ConfigError) as err:
        load_plan(path)
    line = text[: text.index('"S9":')].count("\n") + 1
    assert f"{path}:{line}: captures[0].steps" in str(err.value)
    path.write_text(text.replace('"format": "btfrig-plan/1",', '"format": "btfrig-plan/1"', 1))  # broken JSON and YAML
    with pytest.raises(ConfigError, match=rf"{path}:\d+: YAML syntax error in plan file"):
        load_plan(path)


def test_unreachable_pairs_are_listed_with_reasons(rig_path, tmp_path):
    text = rig_path.read_text().replace("travel_deg: {min: 10.0, max: 160.0}", "travel_deg: {min: 10.0, max: 100.0}", 1)
    text = text.replace("endstop: {min_deg: 8.0, max_deg: 162.0", "endstop: {min_deg: 8.0, max_deg: 102.0", 1)
    short = tmp_path / "short-arm.yaml"
    short.write_text(text)
    plan = build_plan(load_rig(short), "azari22:azari22")
    assert plan.unreachable and len(plan.captures) + len(plan.unreachable) == 484
    assert {(d.reason, d.joint) for d in plan.unreachable} == {("out_of_travel", "S4")}


def test_near_pairs_are_shifted_or_skipped_not_lost(rig, tmp_path):
    # 10.1° apart: clear of the lens (10°) but below the arm's lowest target (10.2° and a bit).
    views = tmp_path / "views.yaml"
    views.write_text("name: near\ndirections:\n  - {theta: 40, phi: 0}\n")
    lights = tmp_path / "lights.yaml"
    lights.write_text("name: near-light\ndirections:\n  - {theta: 50.1, phi: 0}\n  - {theta: 60, phi: 0}\n")
    shifted = build_plan(rig, f"{lights}:{views}", "shift")
    assert [c.action for c in sorted(shifted.captures, key=lambda c: c.light_index)] == ["shifted", "none"]
    moved = next(c for c in shifted.captures if c.action == "shifted")
    assert moved.target.phi_i == pytest.approx(0.0) and moved.target.theta_i == pytest.approx(40 + 1210 * 27 / 3200)  # S4's first target step
    skipped = build_plan(rig, f"{lights}:{views}", "skip")
    assert [(d.reason, d.light_index) for d in skipped.skipped] == [("too_close_to_lens", 0)]
    assert not shifted.unreachable and not skipped.unreachable
