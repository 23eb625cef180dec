"""How angles become steps: one rounding on absolute positions, inside travel, bounded error."""

from __future__ import annotations

import numpy as np
import pytest

from btfrig.planning import joint_steps, kinematics
from btfrig.rig import JOINT_NAMES, load_rig, parse_rig


@pytest.fixture(scope="module")
def rig(rig_path):
    return load_rig(rig_path)


def test_quantisation_error_is_at_most_half_a_microstep_per_joint(rig):
    rng = np.random.default_rng(5)
    q = np.column_stack([rng.uniform(-79, 79, 3000), rng.uniform(-79, 79, 3000), rng.uniform(-360, 360, 3000), rng.uniform(11, 159, 3000)])
    steps = joint_steps.quantise(rig, q)
    assert steps.dtype == np.int64
    back = joint_steps.steps_to_degrees(rig, steps)
    half = np.array([joint_steps.half_step_deg(rig)[n] for n in JOINT_NAMES])
    assert np.all(np.abs(back - q) <= half + 1e-12)


def test_absolute_positions_do_not_accumulate_rounding(rig):
    # 1000 moves of a third of a microstep: quantising each absolute target keeps the
    # position within half a step of the truth; summing rounded increments would not.
    s4 = rig.joints["S4"]
    step = 1 / float(s4.steps_per_degree) / 3
    targets = 20.0 + step * np.arange(1000)
    q = np.tile([0.0, 0.0, 0.0, 0.0], (1000, 1))
    q[:, 3] = targets
    steps = joint_steps.quantise(rig, q)[:, 3]
    assert np.all(np.abs(steps / float(s4.steps_per_degree) - targets) <= 0.5 / float(s4.steps_per_degree) + 1e-12)
    rounded_increments = np.cumsum(np.round(np.diff(targets) * float(s4.steps_per_degree)))
    assert rounded_increments[-1] == 0  # each increment rounds to nothing: it would never move


def test_targets_keep_backlash_room_below_and_round_inside(rig):
    # S4: travel from 10° (1185.2 steps: the first step inside is 1186), backlash 0.2° =
    # 23.7 steps, rounded up to an overshoot of 24 so the last upward leg takes up all the
    # play: targets start at step 1210 (10.209°).
    s4 = rig.joints["S4"]
    assert s4.target_range_deg == (10.2, 160.0)
    assert joint_steps.travel_steps(s4)[0] == 1186 and joint_steps.overshoot_steps(s4) == 24
    assert joint_steps.target_steps(s4) == (1210, 18962)  # 160° = 18962.96 steps
    steps = joint_steps.quantise(rig, np.array([[0.0, 0.0, 0.0, 10.2], [0.0, 0.0, 0.0, 10.0]]))
    assert steps[:, 3].tolist() == [1210, 1210]  # 10.2° rounds to 1209, below the range: nearest inside
    assert s4.steps_to_degrees(1210 - joint_steps.overshoot_steps(s4)) >= s4.travel_deg.min
    assert s4.steps_to_degrees(joint_steps.overshoot_steps(s4)) >= s4.backlash_deg
    assert joint_steps.first_step_at_or_above(rig, "S4", 10.2) == 1210
    assert joint_steps.first_step_at_or_above(rig, "S4", 20.0) == 2371  # 20° = 2370.37 steps


def test_achieved_directions_stay_within_the_half_step_bound(rig):
    bound = joint_steps.half_step_error_bound_deg(rig)
    # S1..S3: 0.5 * 9/80 deg each; S4: 0.5 * 27/3200 deg.
    assert bound == pytest.approx(3 * 0.5 * 9 / 80 + 0.5 * 27 / 3200)
    rng = np.random.default_rng(8)
    t, p = rng.uniform(0, 85, (2000, 2)), rng.uniform(0, 360, (2000, 2))
    wi, wo = kinematics.directions(t[:, 0], p[:, 0]), kinematics.directions(t[:, 1], p[:, 1])
    res = kinematics.inverse_many(rig, wi, wo)
    steps = joint_steps.quantise(rig, res.joint_deg[res.ok])
    err = joint_steps.direction_error_deg(rig, steps, wi[res.ok], wo[res.ok])
    assert err.max() <= bound
    assert err.max() > 0  # quantisation really moves the directions


def test_angle_to_steps_rounds_half_away_from_zero(tmp_path, rig_text):
    # 360 full steps, no microstepping, no gear: one step per degree, so ties are exact floats.
    text = rig_text.replace("full_steps_per_rev: 200\n    microsteps: 16", "full_steps_per_rev: 360\n    microsteps: 1", 1)
    rig = parse_rig(text, tmp_path / "one-step-per-degree.yaml")
    j = rig.joints["S1"]
    assert j.steps_per_degree == 1
    assert [joint_steps.angle_to_steps(j, d) for d in (0.5, -0.5, 1.5, -2.5, 2.4999, -0.4999)] == [1, -1, 2, -3, 2, 0]


def test_steps_and_degrees_round_trip(rig_path):
    rig = load_rig(rig_path)
    for joint in rig.joints.values():
        half = 0.5 / float(joint.steps_per_degree)
        for n in range(-40000, 40000, 997):
            assert joint_steps.angle_to_steps(joint, joint.steps_to_degrees(n)) == n
        for k in range(-3000, 3000, 7):
            deg = k * 0.123456789
            assert abs(joint.steps_to_degrees(joint_steps.angle_to_steps(joint, deg)) - deg) <= half + 1e-12


def test_the_approach_overshoot_takes_up_the_whole_backlash(rig):
    # S1: backlash 0.10° is less than one microstep (0.1125°): the overshoot is one step, not zero.
    s1 = rig.joints["S1"]
    assert joint_steps.overshoot_steps(s1) == 1
    assert joint_steps.approach_via(s1, 100, 50) == 49  # ends moving down: go below first
    assert joint_steps.approach_via(s1, 50, 100) is None and joint_steps.approach_via(s1, 50, 50) is None


def test_rig_file_numbers_are_read_as_their_decimals(tmp_path, rig_text):
    # 0.3° at 10 steps per degree is exactly 3 steps; the binary float 0.3 is a hair below,
    # which would floor to 2 or make the overshoot's ceiling depend on float noise.
    text = rig_text.replace("full_steps_per_rev: 200\n    microsteps: 16", "full_steps_per_rev: 3600\n    microsteps: 1", 1)
    text = text.replace("backlash_deg: 0.10", "backlash_deg: 0.3", 1)
    j = parse_rig(text, tmp_path / "ten-steps-per-degree.yaml").joints["S1"]
    assert j.steps_per_degree == 10 and j.backlash_deg == 0.3
    assert joint_steps.overshoot_steps(j) == 3
