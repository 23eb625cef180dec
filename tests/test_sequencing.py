"""The motion-time model and the ordering that minimises it."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from btfrig.planning import sequencing as sq
from btfrig.planning.motion_time import MoveModel, trapezoid_time
from btfrig.rig import load_rig

CONT = np.array([False, False, True, False])


@pytest.fixture(scope="module")
def model(rig_path):
    return MoveModel.from_rig(load_rig(rig_path))


def test_trapezoid_reaches_full_speed_only_on_long_moves():
    # v = 40 °/s, a = 80 °/s²: full speed needs v²/a = 20° of travel.
    assert trapezoid_time(np.array(80.0), 40.0, 80.0) == pytest.approx(80 / 40 + 40 / 80)
    assert trapezoid_time(np.array(5.0), 40.0, 80.0) == pytest.approx(2 * math.sqrt(5 / 80))
    assert trapezoid_time(np.array(20.0), 40.0, 80.0) == pytest.approx(1.0)
    assert trapezoid_time(np.array(-80.0), 40.0, 80.0) == trapezoid_time(np.array(80.0), 40.0, 80.0)
    # From and to v0 rather than rest: the ramps are shorter by v0/a each, and cover less.
    v0 = 10.0
    assert trapezoid_time(np.array(80.0), 40.0, 80.0, v0) == pytest.approx(
        2 * (40 - v0) / 80 + (80 - (40**2 - v0**2) / 80) / 40)
    assert trapezoid_time(np.array(5.0), 40.0, 80.0, v0) == pytest.approx(2 * (math.sqrt(v0**2 + 80 * 5) - v0) / 80)


# 200 full steps x 16 microsteps per turn; S4 through its 120:9 gear (the default rig)
S1_STEPS_PER_DEG = 3200 / 360
S4_STEPS_PER_DEG = 3200 * 120 / 9 / 360


def test_slowest_axis_sets_the_time_plus_settle(model):
    # +30° on S1 (40 °/s) and +30° on S4 (15 °/s): S4 is slower, and the major axis, whose
    # block starts and ends at the firmware's 100 steps/s.
    t = model.move_time(np.array([30.0, 0, 0, 30.0]))
    assert t == pytest.approx(trapezoid_time(np.array(30.0), 15.0, 30.0, 100 / S4_STEPS_PER_DEG) + 0.5)
    assert t < 30 / 15 + 15 / 30 + 0.5  # faster than from rest to rest
    assert model.move_time(np.zeros(4)) == 0.0  # nothing moves, nothing to settle


def test_backlash_makes_downward_moves_overshoot_and_return(model):
    v0 = 100 / S4_STEPS_PER_DEG
    up = model.move_time(np.array([0, 0, 0, 10.0]))
    down = model.move_time(np.array([0, 0, 0, -10.0]))
    b = math.ceil(0.20 * S4_STEPS_PER_DEG) / S4_STEPS_PER_DEG  # S4's backlash, rounded up to whole steps (24)
    expected_down = (trapezoid_time(np.array(10 + b), 15.0, 30.0, v0) + trapezoid_time(np.array(b), 15.0, 30.0, v0)
                     + 0.5)
    assert down == pytest.approx(expected_down)
    assert down > up
    # S1's 0.10° rounds up to one whole microstep (0.1125°), its own block
    v0_s1 = 100 / S1_STEPS_PER_DEG
    b1 = 1 / S1_STEPS_PER_DEG
    assert model.move_time(np.array([-10.0, 0, 0, 0])) == pytest.approx(
        trapezoid_time(np.array(10 + b1), 40.0, 80.0, v0_s1) + trapezoid_time(np.array(b1), 40.0, 80.0, v0_s1) + 0.5)


def test_single_move_pricing_agrees_with_the_vectorised_model(model):
    rng = np.random.default_rng(4)
    deltas = rng.uniform(-200, 200, (500, 4)) * (rng.random((500, 4)) < 0.7)  # some axes idle
    vec = model.move_time(deltas)
    assert np.allclose([model.move_time_one(d) for d in deltas.tolist()], vec, rtol=1e-12, atol=0)
    poses = small_instance(50, seed=9)
    costs = sq.MoveCosts(model, poses, np.zeros(4), CONT)
    a, b = rng.integers(0, 51, 400), rng.integers(0, 51, 400)
    assert np.allclose([costs.one(int(x), int(y)) for x, y in zip(a, b)], costs.many(a, b), rtol=1e-12, atol=0)


def small_instance(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-60, 60, n), rng.uniform(-60, 60, n), rng.uniform(-180, 180, n), rng.uniform(15, 140, n)])


def test_order_is_a_permutation_no_worse_than_its_construction(model):
    poses = small_instance(300, seed=2)
    start = np.array([0.0, 0.0, 0.0, 10.0])
    o = sq.order_poses(model, poses, start, CONT)
    assert sorted(o.order.tolist()) == list(range(300))
    assert o.cost_s == pytest.approx(sq.path_time(model, poses, start, CONT, o.order))
    assert o.cost_s <= o.construction_cost_s + 1e-9
    assert o.cost_s < 0.6 * sq.path_time(model, poses, start, CONT, np.arange(300))  # random order


def test_small_instances_reach_the_brute_force_optimum(model):
    start = np.array([0.0, 0.0, 0.0, 10.0])
    for seed in range(4):
        poses = small_instance(7, seed=10 + seed)
        best = min(sq.path_time(model, poses, start, CONT, np.array(p)) for p in itertools.permutations(range(7)))
        got = sq.order_poses(model, poses, start, CONT).cost_s
        assert got <= best * 1.02 + 1e-9


def test_unwind_keeps_the_turntable_in_travel_at_least_cost(model):
    # The turntable keeps turning one way (100° per capture): taking the nearest
    # equivalent each time winds the cable to its end; the programme must stay inside
    # travel and pay the least motion time over all choices of equivalents.
    travel = np.array([[-80, 80], [-80, 80], [-370, 370], [10, 160]], float)
    s3 = np.arange(1, 8) * 100.0 % 360.0 - 180.0
    poses = np.column_stack([np.zeros(7), np.linspace(0, 12, 7), s3, np.full(7, 20.0)])
    start = np.array([0.0, 0.0, 0.0, 20.0])
    out = sq.unwind(model, poses, start, CONT, travel)
    assert np.all(out[:, 2] >= -370) and np.all(out[:, 2] <= 370)
    assert np.allclose((out[:, 2] - poses[:, 2]) % 360.0, 0.0)
    assert np.array_equal(np.delete(out, 2, axis=1), np.delete(poses, 2, axis=1))
    got = float(np.sum(model.path_times(out, start)))
    options = [[v + 360 * m for m in (-2, -1, 0, 1, 2) if -370 <= v + 360 * m <= 370] for v in s3]
    best = math.inf
    for combo in itertools.product(*options):
        p = poses.copy()
        p[:, 2] = combo
        best = min(best, float(np.sum(model.path_times(p, start))))
    assert got == pytest.approx(best, rel=1e-12)
