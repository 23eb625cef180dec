"""How angles become steps: one rounding on absolute positions, inside travel, bounded error."""

from __future__ import annotations

import numpy as np
import pytest

from btfrig.planning import joint_steps, kinematics
from btfrig.rig import JOINT_NAMES, load_rig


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
    # S4: travel from 10°, backlash 0.2°: a target approached from below overshoots to
    # target - 0.2°, so targets start at 10.2° (1208.9 steps: the first step is 1209).
    s4 = rig.joints["S4"]
    assert s4.target_range_deg == (10.2, 160.0)
    assert s4.target_steps()[0] == 1209 and s4.steps_to_degrees(1208) < 10.2 <= s4.steps_to_degrees(1209)
    steps = joint_steps.quantise(rig, np.array([[0.0, 0.0, 0.0, 10.2], [0.0, 0.0, 0.0, 10.0]]))
    assert steps[:, 3].tolist() == [1209, 1209]  # rounding to 1209 / below range: nearest inside
    assert s4.steps_to_degrees(1209) - s4.backlash_deg >= s4.travel_deg.min
    assert joint_steps.first_step_at_or_above(rig, "S4", 10.2) == 1209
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
