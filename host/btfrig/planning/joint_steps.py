"""How joint angles become integer microsteps, and what that costs in direction.

The two rules every part of the host shares (the planner, the motion-time model, the
G-code writer, the session runner):

- **Rounding** (`round_half_away`, `angle_to_steps`). Integer microsteps are the truth
  for a joint position. An angle becomes steps with one rounding, to the nearest step
  with halves away from zero, in exact rational arithmetic, on the ABSOLUTE position,
  never on a move's increment, so rounding never accumulates along a plan. The firmware
  rounds a G-code target the same way (docs/firmware-protocol.md, "Units and numbers").
- **Backlash approach** (`overshoot_steps`, `approach_via`, `target_steps`). A joint
  with backlash reaches every target moving up. A move that would end moving down
  first goes `overshoot_steps` below the target, then comes up: the backlash rounded
  UP to whole microsteps, so the last upward leg always takes up all the play. Planned
  targets therefore keep that many steps above the bottom of travel.

Numbers from the rig file (travel, backlash) are read as the decimals written there
(`file_decimal`), as the firmware receives them in `M208`.

A rounding that would leave the joint's target range takes the nearest step inside.
The achieved directions are the forward kinematics of the quantised pose; their angle
to the target is the capture's quantisation error.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np

from btfrig.planning import kinematics
from btfrig.rig import JOINT_NAMES, Joint, Rig


def round_half_away(x: Fraction) -> int:
    """The nearest integer to an exact ratio, halves away from zero.

    Examples
    --------
    >>> [round_half_away(Fraction(n, 2)) for n in (1, -1, 3, -5)]
    [1, -1, 2, -3]
    """
    n = (2 * abs(x.numerator) + x.denominator) // (2 * x.denominator)
    return n if x >= 0 else -n


def angle_to_steps(joint: Joint, deg: float) -> int:
    """The microstep nearest the absolute angle `deg` (the float's exact binary value).

    Examples
    --------
    >>> from btfrig.rig import load_rig
    >>> s1 = load_rig().joints["S1"]          # 80/9 microsteps per degree
    >>> angle_to_steps(s1, 0.05625), angle_to_steps(s1, -0.05625)   # half a step each
    (1, -1)
    """
    return round_half_away(Fraction(float(deg)) * joint.steps_per_degree)


def file_decimal(value: float) -> Fraction:
    """A number of the rig file as the decimal written there (0.1 is 1/10, not the binary float)."""
    return Fraction(repr(float(value)))


def travel_steps(joint: Joint) -> tuple[int, int]:
    """The first and last microstep inside the joint's travel (both inclusive)."""
    spd = joint.steps_per_degree
    return math.ceil(file_decimal(joint.travel_deg.min) * spd), math.floor(file_decimal(joint.travel_deg.max) * spd)


def overshoot_steps(joint: Joint) -> int:
    """How far below a target a downward move first goes: the backlash, rounded up to steps (0 without backlash)."""
    return math.ceil(file_decimal(joint.backlash_deg) * joint.steps_per_degree)


def target_steps(joint: Joint) -> tuple[int, int]:
    """The first and last microstep a plan may aim at: travel, less the overshoot room at the bottom."""
    lo, hi = travel_steps(joint)
    return lo + overshoot_steps(joint), hi


def approach_via(joint: Joint, previous: int, target: int) -> int | None:
    """The step a move from `previous` to `target` passes first, or None to go straight.

    Examples
    --------
    >>> from btfrig.rig import load_rig
    >>> s4 = load_rig().joints["S4"]          # backlash 0.2° = 23.7 steps: overshoot 24
    >>> approach_via(s4, 5000, 3000), approach_via(s4, 3000, 5000)
    (2976, None)
    """
    room = overshoot_steps(joint)
    return target - room if room and target < previous else None


def quantise(rig: Rig, joint_deg: np.ndarray) -> np.ndarray:
    """(N, 4) joint degrees (S1..S4) to (N, 4) int64 microsteps inside the target range."""
    q = np.atleast_2d(np.asarray(joint_deg, float))
    steps = np.empty(q.shape, dtype=np.int64)
    for c, name in enumerate(JOINT_NAMES):
        joint = rig.joints[name]
        lo, hi = target_steps(joint)
        steps[:, c] = [min(hi, max(lo, angle_to_steps(joint, float(d)))) for d in q[:, c]]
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
    lo, hi = target_steps(j)
    return min(hi, max(lo, s))
