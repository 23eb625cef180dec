"""How joint angles become integer microsteps, and what that costs in direction.

Integer microsteps are the truth for a joint position. A target angle becomes steps
with one rounding (half away from zero, exact rational arithmetic) on the ABSOLUTE
position, never on a move's increment, so rounding never accumulates along a plan.
A rounding that would leave the joint's target range (its travel, less the backlash
room at the bottom: see `Joint.target_range_deg`) takes the nearest step inside.

The achieved directions are the forward kinematics of the quantised pose; their angle
to the target is the capture's quantisation error.
"""

from __future__ import annotations

import math

import numpy as np

from btfrig.planning import kinematics
from btfrig.rig import JOINT_NAMES, Rig


def quantise(rig: Rig, joint_deg: np.ndarray) -> np.ndarray:
    """(N, 4) joint degrees (S1..S4) to (N, 4) int64 microsteps inside the target range."""
    q = np.atleast_2d(np.asarray(joint_deg, float))
    steps = np.empty(q.shape, dtype=np.int64)
    for c, name in enumerate(JOINT_NAMES):
        joint = rig.joints[name]
        lo, hi = joint.target_steps()
        steps[:, c] = [min(hi, max(lo, joint.degrees_to_steps(float(d)))) for d in q[:, c]]
    return steps


def steps_to_degrees(rig: Rig, steps: np.ndarray) -> np.ndarray:
    """(N, 4) microsteps to degrees through each joint's exact steps_per_degree."""
    s = np.atleast_2d(np.asarray(steps, dtype=np.int64))
    out = np.empty(s.shape, float)
    for c, name in enumerate(JOINT_NAMES):
        joint = rig.joints[name]
        out[:, c] = [joint.steps_to_degrees(int(v)) for v in s[:, c]]
    return out


def achieved(rig: Rig, steps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ωi, ωo) in the sample's frame actually produced by integer step positions."""
    return kinematics.forward_many(rig, steps_to_degrees(rig, steps))


def direction_error_deg(rig: Rig, steps: np.ndarray, wi: np.ndarray, wo: np.ndarray) -> np.ndarray:
    """Per capture, the larger of the light and view angle errors (degrees) after quantisation."""
    ai, ao = achieved(rig, steps)
    return np.degrees(np.maximum(kinematics.angle_between(ai, wi), kinematics.angle_between(ao, wo)))


def half_step_error_bound_deg(rig: Rig) -> float:
    """Largest direction error that half a microstep per joint can cause (degrees).

    A rotation by δ moves any unit vector by at most δ, and ωi = Rᵀ·l(α) passes
    through every joint, so the light's error is at most the sum over all joints of
    half a microstep; the view (ωo = Rᵀ·c) passes through the sample joints only.
    """
    return sum(0.5 / float(rig.joints[n].steps_per_degree) for n in JOINT_NAMES)


def half_step_deg(rig: Rig) -> dict[str, float]:
    """Half a microstep of each joint, in degrees of that joint."""
    return {n: 0.5 / float(rig.joints[n].steps_per_degree) for n in JOINT_NAMES}


def first_step_at_or_above(rig: Rig, joint: str, deg: float) -> int:
    """The smallest microstep whose position is at least `deg` (and inside the target range)."""
    j = rig.joints[joint]
    s = math.ceil(float(deg) * float(j.steps_per_degree) - 1e-9)
    while j.steps_to_degrees(s) < deg:
        s += 1
    lo, hi = j.target_steps()
    return min(hi, max(lo, s))
