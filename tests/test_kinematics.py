"""Forward and inverse kinematics: conventions, round trips, limits and the reasons why not."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from btfrig.planning import kinematics as k
from btfrig.rig import JOINT_NAMES, load_rig, parse_rig
from btfrig.planning.schemes import named_scheme

ROUND_TRIP_RAD = 1e-9


@pytest.fixture(scope="module")
def rig(rig_path):
    return load_rig(rig_path)


def variant(rig_path: Path, *edits: tuple[str, str]):
    text = rig_path.read_text()
    for old, new in edits:
        assert old in text
        text = text.replace(old, new, 1)
    return parse_rig(text, Path("variant.yaml"))


def random_pairs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = rng.uniform(0, 90, (n, 2))
    p = rng.uniform(0, 360, (n, 2))
    return k.directions(t[:, 0], p[:, 0]), k.directions(t[:, 1], p[:, 1])


def rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def ry(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rz(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def test_bonn_angle_convention():
    assert np.allclose(k.direction(0, 123), [0, 0, 1])
    assert np.allclose(k.direction(90, 90), [0, 1, 0])  # φ counter-clockwise from +x
    assert k.angles(k.direction(30, 350)) == pytest.approx((30, 350))
    assert k.angles(np.array([0.0, 0.0, 1.0])) == (0.0, 0.0)


def test_default_geometry_matches_the_architecture(rig):
    q = {"S1": 20.0, "S2": -35.0, "S3": 70.0, "S4": 40.0}
    r = rx(math.radians(20)) @ ry(math.radians(-35)) @ rz(math.radians(70))
    assert np.allclose(k.sample_rotation(rig, q), r, atol=1e-12)
    assert np.allclose(k.camera_direction_world(rig), [0, 0, 1])
    a = math.radians(40)
    assert np.allclose(k.light_direction_world(rig, 40), [math.sin(a), 0, math.cos(a)])
    wi, wo = k.forward(rig, q)
    assert np.allclose(wo, r.T @ [0, 0, 1]) and np.allclose(wi, r.T @ [math.sin(a), 0, math.cos(a)])
    # Home pose: the sample faces the camera, the light 40° off it in the x-z plane.
    wi0, wo0 = k.forward(rig, {"S1": 0, "S2": 0, "S3": 0, "S4": 40})
    assert np.allclose(wo0, [0, 0, 1]) and k.angles(wi0) == pytest.approx((40, 0))


def test_forward_many_matches_forward(rig):
    rng = np.random.default_rng(3)
    q = rng.uniform(-60, 60, (20, 4))
    wi, wo = k.forward_many(rig, q)
    for row, a, b in zip(q, wi, wo):
        fi, fo = k.forward(rig, dict(zip(JOINT_NAMES, row)))
        assert np.allclose(fi, a, atol=1e-14) and np.allclose(fo, b, atol=1e-14)


def test_round_trip_on_random_reachable_targets(rig):
    wi, wo = random_pairs(4000, seed=1)
    res = k.inverse_many(rig, wi, wo)
    assert res.ok.sum() > 2000  # most random pairs are reachable; the rest say why
    fi, fo = k.forward_many(rig, res.joint_deg[res.ok])
    assert k.angle_between(fi, wi[res.ok]).max() < ROUND_TRIP_RAD
    assert k.angle_between(fo, wo[res.ok]).max() < ROUND_TRIP_RAD
    for name, col in zip(JOINT_NAMES, res.joint_deg[res.ok].T):
        j = rig.joints[name]
        assert col.min() >= j.travel_deg.min - 1e-9 and col.max() <= j.travel_deg.max + 1e-9
    assert {r for r in res.reason if r} <= {"too_close_to_lens", "out_of_travel", "singular"}


def test_every_non_coincident_ubo81_pair_is_reachable(rig):
    d = named_scheme("ubo81").directions
    li, vi = np.repeat(np.arange(81), 81), np.tile(np.arange(81), 81)
    wi, wo = k.directions(d[li, 0], d[li, 1]), k.directions(d[vi, 0], d[vi, 1])
    res = k.inverse_many(rig, wi, wo)
    assert res.ok.sum() == 6480
    assert set(np.flatnonzero(~res.ok).tolist()) == set(np.flatnonzero(li == vi).tolist())
    assert all(res.reason[i] == "too_close_to_lens" for i in np.flatnonzero(~res.ok))
    q = res.joint_deg[res.ok]
    assert np.abs(q[:, :2]).max() <= 75 + 1e-9  # docs/architecture.md: |S1|, |S2| <= 75°
    # ... and α between 14.1° and 150° (the closest and the farthest pairs of the set).
    assert q[:, 3].min() == pytest.approx(14.106, abs=1e-3)
    assert q[:, 3].max() == pytest.approx(150.0, abs=1e-9)


def test_scalar_inverse_agrees_and_prefers_the_previous_turntable_angle(rig):
    wi, wo = k.direction(45, 30), k.direction(60, 200)
    q = k.inverse(rig, wi, wo)
    res = k.inverse_many(rig, wi[None], wo[None])
    assert np.allclose([q[n] for n in JOINT_NAMES], res.joint_deg[0])
    assert -180 <= q["S3"] <= 180
    near = k.inverse(rig, wi, wo, previous={**q, "S3": q["S3"] + 350})
    assert near["S3"] == pytest.approx(q["S3"] + 360)  # same pose, the equivalent nearest 350° on
    fi, fo = k.forward(rig, near)
    assert k.angle_between(fi, wi) < ROUND_TRIP_RAD and k.angle_between(fo, wo) < ROUND_TRIP_RAD


def test_unreachable_says_why(rig, rig_path):
    with pytest.raises(k.Unreachable) as err:
        k.inverse(rig, k.direction(30, 40), k.direction(30, 40))
    assert err.value.reason == "too_close_to_lens" and "10.0°" in str(err.value)
    with pytest.raises(k.Unreachable) as err:
        k.inverse(rig, k.direction(35, 40), k.direction(30, 40))  # 5° apart
    assert err.value.reason == "too_close_to_lens"
    with pytest.raises(k.Unreachable) as err:
        k.inverse(rig, k.direction(90, 0), k.direction(90, 180))
    assert err.value.reason == "singular"
    # With the tilts limited to ±30°, a grazing view is out of S1's or S2's travel.
    tight = variant(rig_path, ("travel_deg: {min: -80.0, max: 80.0}", "travel_deg: {min: -30.0, max: 30.0}"),
                    ("endstop: {min_deg: -82.0, max_deg: 82.0", "endstop: {min_deg: -32.0, max_deg: 32.0"))
    with pytest.raises(k.Unreachable) as err:
        k.inverse(tight, k.direction(60, 0), k.direction(75, 90))
    assert err.value.reason == "out_of_travel" and err.value.joint in ("S1", "S2")
    assert "outside its travel" in str(err.value)
    # An arm that stops at 100° cannot put the light 150° from the camera.
    short = variant(rig_path, ("travel_deg: {min: 10.0, max: 160.0}", "travel_deg: {min: 10.0, max: 100.0}"),
                    ("endstop: {min_deg: 8.0, max_deg: 162.0", "endstop: {min_deg: 8.0, max_deg: 102.0"))
    with pytest.raises(k.Unreachable) as err:
        k.inverse(short, k.direction(75, 0), k.direction(75, 180))
    assert err.value.reason == "out_of_travel" and err.value.joint == "S4"


def test_other_geometries_from_the_rig_file_round_trip(rig_path):
    # Outer ring about y, inner about x; a camera tilted off the turntable's home normal.
    other = variant(
        rig_path,
        ("rotation_axis: [1, 0, 0]", "rotation_axis: [0, 1, 0]"),
        ("rotation_axis: [0, 1, 0]     # the outer ring's Y", "rotation_axis: [1, 0, 0]     # the outer ring's X"),
        ("direction: [0, 0, 1]", "direction: [0, 0.2, 1]"),
    )
    wi, wo = random_pairs(1500, seed=7)
    res = k.inverse_many(other, wi, wo)
    assert res.ok.sum() > 500
    fi, fo = k.forward_many(other, res.joint_deg[res.ok])
    assert k.angle_between(fi, wi[res.ok]).max() < ROUND_TRIP_RAD
    assert k.angle_between(fo, wo[res.ok]).max() < ROUND_TRIP_RAD
